"""The arm's weight wrench fed forward in the inner loop (SafetySettings.arm_weight_feedforward,
kinematics.hpp arm_weight_wrench, dob.hpp w_model; docs/controller.md "Arm weight feed-forward").

- the wrench is the gradient of the arm's potential energy sum_k m_k g z_k w.r.t. the Euler
  angles (central finite differences through the numpy reference's kinematics), its force rows
  zero, and C++ equals the numpy reference;
- a hovering vehicle swinging its arm sideways (the move that drove a generated forest flight's
  rotors to 1.02 N without any disturbance): with the feed-forward the attitude stays within a
  fraction of the tilt the DOB's lag leaves without it (measured 0.005 vs 0.099 rad), the rotors
  keep their margin (3.85 N vs 0.00 N: saturated) and the position holds (3.7 mm vs 0.24 m);
- off, the controller is the same as before (eq. 15 as printed): d^ carries the arm's weight.
"""
from __future__ import annotations

import numpy as np
import pytest

from sqam_tools import _core
from sqam_tools.control import Controller, simulate_controlled
from sqam_tools.reference.model import AerialManipulator as RefAM


def _potential(ref: RefAM, q, theta) -> float:
    pts = ((1, [ref.l[0] / 2, 0, 0]), (2, [ref.l[1] / 2, 0, 0]), (2, [ref.l[1], 0, 0]))
    xi = np.r_[q, theta]
    return float(sum(m * ref.g * ref._position(f, r, xi)[2] for m, (f, r) in zip(ref.arm_masses, pts)))


def test_arm_weight_wrench_is_the_potential_gradient(am, rng, cases):
    ref = RefAM(am.config)
    for _ in range(max(20, cases // 2)):
        q = np.r_[rng.uniform(-2, 2, 3), rng.uniform(-0.6, 0.6, 2), rng.uniform(-np.pi, np.pi)]
        theta = rng.uniform(np.radians(am.config["arm"]["joint_min_deg"]), np.radians(am.config["arm"]["joint_max_deg"]))
        w = np.asarray(am.arm_weight_wrench(q, theta))
        np.testing.assert_allclose(w, ref.arm_weight_wrench(q, theta), rtol=1e-12, atol=1e-12)
        assert np.all(w[:3] == 0.0)
        fd = np.zeros(3)
        h = 1e-6
        for i in range(3):
            dq = np.zeros(6)
            dq[3 + i] = h
            fd[i] = (_potential(ref, q + dq, theta) - _potential(ref, q - dq, theta)) / (2 * h)
        np.testing.assert_allclose(w[3:], fd, rtol=1e-6, atol=1e-8)
    with pytest.raises(ValueError):
        am.arm_weight_wrench(np.r_[0, 0, 1, np.nan, 0, 0], np.zeros(3))


def _arm_swing(am, feedforward: bool):
    """Hover at 1 m while joint 1 swings from 0 to -1 rad (min-jerk, 2 s) and joint 3 to -0.9 rad."""
    q0 = np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    target = np.array([-1.0, 0.0, -0.9])

    def th(t):
        x = np.clip((t - 0.5) / 2.0, 0.0, 1.0)
        return target * x * x * x * (10 - 15 * x + 6 * x * x)

    def thd(t):
        x = np.clip((t - 0.5) / 2.0, 0.0, 1.0)
        return target * 30 * x * x * (1 - x) ** 2 / 2.0

    return simulate_controlled(am, duration=6.0, q_t=q0, theta_t=th, theta_dot_t=thd, q0=q0, theta0=np.zeros(3),
                               safety={"arm_weight_feedforward": feedforward})


def test_arm_swing_keeps_the_attitude_with_the_feedforward(am):
    on, off = _arm_swing(am, True), _arm_swing(am, False)
    tilt = {k: float(np.abs(r["q"][:, 3:5]).max()) for k, r in (("on", on), ("off", off))}
    v = am.config["vehicle"]
    margin = {k: float(min(r["T"].min() - v["thrust_min"], v["thrust_max"] - r["T"].max())) for k, r in
              (("on", on), ("off", off))}
    print(f"max tilt: feed-forward {tilt['on']:.4f} rad, without {tilt['off']:.4f} rad; "
          f"thrust margin {margin['on']:.2f} N vs {margin['off']:.2f} N")
    assert tilt["off"] > 0.02  # the DOB's lag: the arm's changing weight torque tilts the vehicle
    assert tilt["on"] < 0.3 * tilt["off"]
    assert margin["on"] > margin["off"] + 1.0
    err = {k: float(np.abs(r["q"][:, :3] - [0.0, 0.0, 1.0]).max()) for k, r in (("on", on), ("off", off))}
    assert err["on"] < 0.01 and err["off"] > 3 * err["on"]  # measured: 3.7 mm vs 0.24 m (rotors saturated)
    assert np.all(np.isin(on["status"], (_core.Status.solved.value, _core.Status.solved_relaxed.value)))


def test_feedforward_off_leaves_the_weight_to_the_dob(am):
    """At rest with the arm out, the DOB's estimate carries the arm's weight torque without the
    feed-forward and (nearly) nothing of it with it."""
    q0 = np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    theta = np.array([-1.0, 0.3, -0.9])
    w = np.asarray(am.arm_weight_wrench(q0, theta))
    d = {}
    for ff in (True, False):
        c = Controller(am, (), {"arm_weight_feedforward": ff})
        log = simulate_controlled(am, duration=3.0, q_t=q0, theta_t=theta, q0=q0, theta0=theta, controller=c)
        out = c.step(log["q"][-1], log["q_dot"][-1], log["theta"][-1], log["theta_dot"][-1], q0, theta)
        d[ff] = np.asarray(out["d_hat"])
    # without: d^ (rotational rows) ~ C + G - tau ~ -w (the rotors supply w, the model does not)
    np.testing.assert_allclose(d[False][3:], -w[3:], atol=0.05 * np.abs(w[3:]).max() + 1e-3)
    assert np.abs(d[True][3:]).max() < 0.05 * np.abs(w[3:]).max() + 1e-3
