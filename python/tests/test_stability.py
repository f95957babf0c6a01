"""Local stability of the DOB inner loop at a hover with the arm coupling (sqam_tools.stability).

The linearization is checked against the discrete C++ closed loop (plant + DobController at 1 kHz)
from a small perturbation; its verdicts are checked the same way: Table 2's gains are stable over
the sweep's mass / inertia envelope, and a Q-filter fast enough to meet the motor lag is unstable,
which the C++ loop confirms by diverging.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from sqam_tools import model as md
from sqam_tools.config import load_config
from sqam_tools.model import AerialManipulator
from sqam_tools.stability import ARM_POSES, HoverLoop, envelope_study

DEPLOYED = np.array(ARM_POSES["deployed"], float)


def _robot(**controller):
    cfg = load_config()
    cfg["controller"] = {**cfg["controller"], **controller}
    return AerialManipulator(cfg)


def _perturbed_flight(am, theta, dp, droll, duration):
    """(linearization, e0, log) for a flight of model.simulate from the hover perturbed by dp [m]
    and droll [rad], the DOB warm-started at the perturbed pose (model.simulate's default)."""
    h = HoverLoop(am, theta)
    lin = h.linearize()
    q0 = h.q_d + np.r_[dp, droll, 0.0, 0.0]
    _, T0 = md.plant_at_rest(am, {}, q0, theta)
    e0 = np.zeros(48)
    e0[0:3], e0[6] = dp, droll
    e0[18:24] = T0 - h.z_eq[19:25]                                   # rotor thrusts
    e0[24:30] = q0 - h.q_d                                           # q-filter at rest on q0
    e0[36:42] = am.solve_mass(q0[3:], am.allocation(q0[3:]) @ T0) - h.z_eq[37:43]  # p-filter on the hold
    log = md.simulate(am, duration=duration, q_d=h.q_d, theta_d=theta, q0=q0, theta0=theta)
    return h, lin, e0, log


def test_linearization_predicts_the_cpp_closed_loop():
    am = AerialManipulator()
    h, lin, e0, log = _perturbed_flight(am, DEPLOYED, np.array([0.01, -0.005, 0.008]), 0.005, 3.0)
    assert lin.stable
    t = log["t"][::50]
    pred = np.array([scipy.linalg.expm(lin.A * tk) @ e0 for tk in t])
    sim = np.c_[log["q"][::50, :3] - h.q_d[:3], log["q"][::50, 3]]
    err = np.abs(sim - np.c_[pred[:, 0:3], pred[:, 6]])
    # 10 mm / 5 mrad initial errors: the 1 kHz ZOH loop and the continuous linear model agree to
    # ~7 um (discretization and second-order terms); a wrong Jacobian column would not
    assert err.max() < 5e-5, err.max()
    assert np.abs(sim[-1]).max() < 0.3 * np.abs(sim[0]).max()        # and the error has decayed


def test_table2_gains_are_stable_over_the_sweep_envelope():
    rows = envelope_study()   # 3 arm poses x mass error +-10 % x inertia error +-20 %
    assert len(rows) == 27 and all(r["stable"] for r in rows)
    # measured: slowest mode -0.654 1/s (deployed arm; the Q-filter's -1/eps = -1.05 without the arm)
    assert max(r["spectral_abscissa"] for r in rows) < -0.5
    assert min(r["min_damping"] for r in rows) > 0.3


def test_the_arm_coupling_moves_the_slowest_mode():
    """Without the arm's coupling the slowest pole is the Q-filter's double pole -1/eps (or the
    PD's); the deployed arm slows it (-0.65 1/s against -1/0.95 = -1.05): a fact of the coupled plant,
    not of the nominal design, which is what the study is for."""
    eps = load_config()["controller"]["dob_eps"][0]
    stowed = HoverLoop(theta=ARM_POSES["stowed"]).linearize()
    deployed = HoverLoop(theta=DEPLOYED).linearize()
    assert deployed.spectral_abscissa > stowed.spectral_abscissa
    assert deployed.spectral_abscissa > -1.0 / eps + 0.1


def test_a_fast_q_filter_meets_the_motor_lag_and_the_cpp_loop_diverges():
    am = _robot(dob_eps=[0.003] * 6)
    lin = HoverLoop(am, DEPLOYED).linearize()
    assert not lin.stable
    lam = lin.eigenvalues[0]
    assert lam.real > 0 and abs(lam.imag) > 30.0          # an oscillation of ~12 Hz, growing
    log = md.simulate(am, duration=3.0, q_d=[0, 0, 1, 0, 0, 0], theta_d=DEPLOYED, q0=[0.001, 0, 1, 0, 0, 0],
                      theta0=DEPLOYED)
    dev = np.abs(log["q"][:, :3] - [0, 0, 1]).max(axis=1)
    assert dev[-500:].max() > 20 * dev[:100].max()        # the C++ loop diverges too
    # Table 2 from the same start does not
    log2 = md.simulate(AerialManipulator(), duration=3.0, q_d=[0, 0, 1, 0, 0, 0], theta_d=DEPLOYED,
                       q0=[0.001, 0, 1, 0, 0, 0], theta0=DEPLOYED)
    assert np.abs(log2["q"][-500:, :3] - [0, 0, 1]).max() < 1e-3


def test_zero_dob_start_is_flown_and_converges():
    """The DOB's initial state is an option (model.simulate / control.simulate_controlled
    ``dob_warm_start``): converged on the hold wrench (default) or zero (d^ = 0: the arm's weight
    torque and the mass error not yet estimated). From zero the vehicle sags and recovers."""
    am = AerialManipulator()
    sc = {"mass_error": 0.08}
    q_h = np.array([0, 0, 1.0, 0, 0, 0])
    cold = md.simulate(am, duration=12.0, q_d=q_h, theta_d=DEPLOYED, theta0=DEPLOYED, scenario=sc, dob_warm_start=False)
    warm = md.simulate(am, duration=12.0, q_d=q_h, theta_d=DEPLOYED, theta0=DEPLOYED, scenario=sc, dob_warm_start=True)
    e_cold = np.linalg.norm(cold["q"][:, :3] - q_h[:3], axis=1)
    e_warm = np.linalg.norm(warm["q"][:, :3] - q_h[:3], axis=1)
    assert e_warm.max() < 1e-3                           # converged start: nothing to estimate
    assert e_cold.max() > 10 * e_warm.max()              # zero start: a real transient ...
    assert e_cold.max() < 0.25                           # ... bounded ...
    assert e_cold[-1000:].max() < 0.02 * e_cold.max()    # ... and gone by the end
    assert np.all(np.isfinite(cold["T_cmd"]))


def test_gains_are_validated():
    with pytest.raises(ValueError, match=r"gains.dob_eps = .* must be 6 finite positive numbers"):
        HoverLoop(gains={"dob_eps": [0.9] * 5})
