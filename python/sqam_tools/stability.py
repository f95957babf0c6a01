"""Local stability of the DOB inner loop (eq. 15) around a hover, with the plant's arm coupling.

The controller's model (am_model.hpp) is the rigid base: M^(phi) = diag(m, Q^T J Q), C^, G^; the
simulated plant (sim/plant.hpp) carries the arm as three point masses on servo-driven joints, so
its inertia is coupled (the arm's centre of mass off the base origin couples translation and
rotation) and its weight torque changes with the attitude; the motors lag (first order) and the
plant may have a mass / inertia error. Eq. 15's disturbance observer is what absorbs all of that,
and the paper's condition a0/a1^2 > 1/2 (which its own Table 2 violates: 1/4) is a sufficient
condition for a nominal model, not a statement about this coupling. This module answers the
question numerically: the closed loop "C++ plant + eq. 15" is linearized at a hover, and its
eigenvalues say whether (and how fast) small errors die out.

The closed loop in continuous time, on z = [plant state x (25: p, v, quaternion, body rate,
theta, theta_dot, rotor thrusts); the four Q-filter states q1, q2 (filter of q), p1, p2 (filter
of M^-1 tau), 6 each]:

* measurement q = [p; ZYX Euler], q_dot = [v; Euler rates] (``Plant.measure``, no noise);
* d^ = -M^ (p1 - q2_dot) + C^ + G^ with q2_dot = k0 (q - q1) - k1 q2 (dob.cpp ``d_hat``),
  tau = M^ (K_d (0 - q_dot) + K_p (q_d - q)) + C^ + G^ - d^, T_cmd = B^-1(phi) tau (``step``);
* filters q1' = q2, q2' = k0 (q - q1) - k1 q2 and p1' = p2, p2' = k0 (M^-1 tau - p1) - k1 p2
  with k0 = a0 / eps^2, k1 = a1 / eps (the per-axis Q-filter a0 / (eps^2 s^2 + a1 eps s + a0));
* x' = ``Plant.derivative(x, T_cmd, theta_d, t)`` (the C++ plant's right-hand side: rigid body with
  the arm's reaction, servos, motor lag).

The controller runs at 1 kHz with zero-order-hold filters (dob.cpp); the continuous model is its
limit dt -> 0, accurate while the loop's poles are far below 1 kHz (they are: |s| < 60 rad/s). The
test suite checks the linearization against the discrete C++ closed loop (``model.simulate``) from a
small perturbation. The Jacobian is taken by central differences on the 48 error coordinates (the
attitude as a body-frame rotation vector instead of the quaternion's 4 numbers).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _core
from .model import AerialManipulator, plant_at_rest

_N_PLANT = 25  # pack(PlantState): p 0:3, v 3:6, quat 6:10 (w, x, y, z), omega 10:13, theta 13:16, theta_dot 16:19, thrust 19:25
_N_ERR = 48    # 24 plant error coordinates + 24 filter states


def _qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _qexp(dtheta):
    """Unit quaternion of the rotation vector dtheta (w, x, y, z)."""
    a = float(np.linalg.norm(dtheta))
    if a < 1e-300:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.r_[np.cos(0.5 * a), np.sin(0.5 * a) * np.asarray(dtheta) / a]


@dataclass
class Linearization:
    """The closed loop's Jacobian at a hover and what its eigenvalues say."""
    A: np.ndarray            # (48, 48) d z_err' / d z_err
    eigenvalues: np.ndarray  # (48,) sorted by real part, largest first
    z_eq: np.ndarray         # (49,) the equilibrium (plant state + filter states)
    theta: np.ndarray        # (3,) arm pose [rad]
    mass_error: float
    inertia_error: float

    @property
    def spectral_abscissa(self) -> float:
        """max Re(lambda) [1/s]: < 0 is locally exponentially stable."""
        return float(self.eigenvalues.real.max())

    @property
    def stable(self) -> bool:
        return self.spectral_abscissa < 0.0

    @property
    def slowest_time_constant(self) -> float:
        """-1 / max Re(lambda) [s] (inf when not stable)."""
        s = self.spectral_abscissa
        return float(-1.0 / s) if s < 0.0 else float("inf")

    @property
    def min_damping(self) -> float:
        """Smallest damping ratio -Re / |lambda| over the eigenvalues [-]."""
        lam = self.eigenvalues[np.abs(self.eigenvalues) > 1e-9]
        return float(np.min(-lam.real / np.abs(lam)))


class HoverLoop:
    """The continuous closed loop of the C++ plant and eq. 15's inner loop at one hover.

    am: the robot; theta: arm pose held by the servos [rad]; mass_error / inertia_error: the
    plant's relative errors (PlantConditions); q_d: the hover pose (default [0, 0, 1, 0, 0, 0]).
    gains: optional overrides of the controller section (Kp, Kd, dob_a0, dob_a1, dob_eps; 6-vectors).
    """

    def __init__(self, am: AerialManipulator | None = None, theta=(0.0, 0.0, 0.0), mass_error: float = 0.0,
                 inertia_error: float = 0.0, q_d=(0.0, 0.0, 1.0, 0.0, 0.0, 0.0), gains: dict | None = None):
        self.am = am if isinstance(am, AerialManipulator) else AerialManipulator(am)
        c = {**self.am.config["controller"], **(gains or {})}
        for k in ("Kp", "Kd", "dob_a0", "dob_a1", "dob_eps"):
            v = np.asarray(c[k], float)
            if v.shape != (6,) or not np.all(np.isfinite(v)) or not np.all(v > 0):
                raise ValueError(f"gains.{k} = {c[k]!r} must be 6 finite positive numbers")
        self.Kp, self.Kd = np.asarray(c["Kp"], float), np.asarray(c["Kd"], float)
        eps = np.asarray(c["dob_eps"], float)
        self.k0 = np.asarray(c["dob_a0"], float) / eps**2
        self.k1 = np.asarray(c["dob_a1"], float) / eps
        self.theta = np.asarray(theta, float).reshape(3)
        self.q_d = np.asarray(q_d, float).reshape(6)
        self.mass_error, self.inertia_error = float(mass_error), float(inertia_error)
        self.plant, T_hold = plant_at_rest(self.am, {"mass_error": self.mass_error,
                                                     "inertia_error": [self.inertia_error] * 3}, self.q_d, self.theta)
        x_eq = np.asarray(self.plant.state.to_vector(), float)
        x_eq[19:25] = T_hold  # the plant's exact hover thrusts (plant_at_rest clips them to the limits)
        tau_eq = self.am.allocation(self.q_d[3:]) @ T_hold
        u_eq = self.am.solve_mass(self.q_d[3:], tau_eq)
        self.z_eq = np.r_[x_eq, self.q_d, np.zeros(6), u_eq, np.zeros(6)]
        self._q_eq = x_eq[6:10].copy()
        self._q_eq_inv = self._q_eq * np.array([1.0, -1.0, -1.0, -1.0])

    # --- the nonlinear closed loop ---------------------------------------------------------
    def measure(self, x):
        """(q, q_dot) of a plant state vector, as the plant's sensors give them (no noise)."""
        self.plant.reset(_core.PlantState.from_vector(x))
        q, qd = self.plant.measure()
        return np.asarray(q, float), np.asarray(qd, float)

    def command(self, x, q1, q2, p1):
        """(T_cmd, M^-1 tau, q, q2_dot) of eq. 15 at plant state x and filter states."""
        q, qd = self.measure(x)
        phi, phid = q[3:], qd[3:]
        core = self.am.core
        M = np.asarray(core.mass_matrix(phi))
        CG = np.asarray(core.coriolis(phi, phid)) + np.asarray(core.gravity())
        q2_dot = self.k0 * (q - q1) - self.k1 * q2
        d_hat = -M @ (p1 - q2_dot) + CG
        tau = M @ (self.Kd * (0.0 - qd) + self.Kp * (self.q_d - q)) + CG - d_hat
        T = np.asarray(core.thrusts(phi, tau))
        return T, np.asarray(core.solve_mass(phi, tau)), q, q2_dot

    def rhs(self, z):
        """z' of the full closed-loop state z (49)."""
        x = z[:_N_PLANT]
        q1, q2, p1, p2 = (z[_N_PLANT + 6 * i:_N_PLANT + 6 * (i + 1)] for i in range(4))
        T, u, q, q2_dot = self.command(x, q1, q2, p1)
        dx = np.asarray(self.plant.derivative(x, T, self.theta, 0.0), float)
        return np.r_[dx, q2, q2_dot, p2, self.k0 * (u - p1) - self.k1 * p2]

    # --- error coordinates -------------------------------------------------------------------
    def compose(self, e):
        """The full state z (49) of error coordinates e (48) around the equilibrium."""
        e = np.asarray(e, float)
        z = self.z_eq.copy()
        z[0:6] += e[0:6]
        z[6:10] = _qmul(self._q_eq, _qexp(e[6:9]))
        z[10:25] += e[9:24]
        z[25:49] += e[24:48]
        return z

    def error_rate(self, zdot):
        """The error coordinates' rates (48) of a full-state rate z' near the equilibrium."""
        dq = _qmul(self._q_eq_inv, zdot[6:10])
        return np.r_[zdot[0:6], 2.0 * dq[1:4], zdot[10:25], zdot[25:49]]

    def jacobian(self, h: float = 1e-6) -> np.ndarray:
        A = np.zeros((_N_ERR, _N_ERR))
        for j in range(_N_ERR):
            e = np.zeros(_N_ERR)
            e[j] = h
            A[:, j] = (self.error_rate(self.rhs(self.compose(e))) - self.error_rate(self.rhs(self.compose(-e)))) / (2 * h)
        return A

    def linearize(self, h: float = 1e-6) -> Linearization:
        r = self.error_rate(self.rhs(self.z_eq))
        if not np.all(np.abs(r) < 1e-6):
            raise ValueError(f"not an equilibrium: |z'| = {np.abs(r).max():.3g} at the hover (theta = {self.theta.tolist()})")
        A = self.jacobian(h)
        lam = np.linalg.eigvals(A)
        lam = lam[np.argsort(-lam.real)]
        return Linearization(A, lam, self.z_eq.copy(), self.theta.copy(), self.mass_error, self.inertia_error)


#: Arm poses of the study: stowed, deployed forward (the mission's reach), and reaching down/out.
ARM_POSES = {"stowed": (0.0, 0.0, 0.0), "deployed": (0.0, 0.45, -0.6), "reach_out": (0.8, 0.2, 0.9)}


def envelope_study(am: AerialManipulator | None = None, mass_errors=(-0.1, 0.0, 0.1), inertia_errors=(-0.2, 0.0, 0.2),
                   poses: dict | None = None, gains: dict | None = None) -> list[dict]:
    """The linearization over a grid of arm poses and plant errors (default: the sweep envelope's
    +-10 % mass and +-20 % inertia). One row per case: spectral abscissa, slowest time constant,
    smallest damping."""
    am = am if isinstance(am, AerialManipulator) else AerialManipulator(am)
    rows = []
    for name, th in (poses or ARM_POSES).items():
        for me in mass_errors:
            for ie in inertia_errors:
                lin = HoverLoop(am, th, me, ie, gains=gains).linearize()
                rows.append({"pose": name, "theta": list(th), "mass_error": me, "inertia_error": ie,
                             "spectral_abscissa": lin.spectral_abscissa, "slowest_time_constant_s": lin.slowest_time_constant,
                             "min_damping": lin.min_damping, "stable": lin.stable})
    return rows


def format_study(rows: list[dict]) -> str:
    """A markdown table of :func:`envelope_study` rows, worst case per arm pose."""
    out = ["| arm pose | theta [rad] | cases | worst max Re(lambda) [1/s] | slowest time constant [s] | smallest damping | all stable |",
           "|---|---|---|---|---|---|---|"]
    for pose in dict.fromkeys(r["pose"] for r in rows):
        rs = [r for r in rows if r["pose"] == pose]
        w = max(rs, key=lambda r: r["spectral_abscissa"])
        out.append(f"| {pose} | {w['theta']} | {len(rs)} | {w['spectral_abscissa']:.3f} | {w['slowest_time_constant_s']:.2f} | "
                   f"{min(r['min_damping'] for r in rs):.3f} | {all(r['stable'] for r in rs)} |")
    return "\n".join(out)


def main(argv=None) -> int:
    """``python -m sqam_tools.stability [--eps E]``: the envelope study of the bundled robot."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m sqam_tools.stability", description=__doc__.split("\n\n")[0])
    ap.add_argument("--eps", type=float, default=None, help="override controller.dob_eps on every axis")
    ap.add_argument("--a1", type=float, default=None, help="override controller.dob_a1 on every axis")
    args = ap.parse_args(argv)
    gains = {}
    if args.eps is not None:
        gains["dob_eps"] = [args.eps] * 6
    if args.a1 is not None:
        gains["dob_a1"] = [args.a1] * 6
    print(format_study(envelope_study(gains=gains or None)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
