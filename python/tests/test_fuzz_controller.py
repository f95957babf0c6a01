"""Hypothesis fuzz of Controller.step (controller.hpp): random states (NaN, inf, gimbal lock at
pitch = +-pi/2, huge velocities), random obstacle sets (random SQs with exponents at the range
ends, overlapping the robot), several steps per example (warm starts). Properties:

* the thrusts are always finite and within [T_min, T_max]: to 1e-9 of eq. 18's cancelling terms
  plus 1e-9 N (_thrust_tol; at a rate of 1e6 rad/s |T0| ~ 1e12 N), the safe command exactly;
* the status is truthful: a non-finite input gives invalid_input / non_finite_input, a pitch in
  gimbal lock gives invalid_input / gimbal_lock, both with the documented safe command
  (Controller.safe_thrust); a valid input gives solved (every QP row of the step holds at the
  returned x: thrust rows and the normalized HOCBF rows of eq. 21), solved_relaxed (with a
  positive slack reported) or a QP failure status (with the safe or thrust-only command); a
  finite input so large that the step overflows (|.| > 1e6 only) gives invalid_input with an
  error and the safe command;
* exponents beyond the supported range are refused at set-up with an error naming eps.
"""
import math

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import event, given, settings  # noqa: E402
from hypothesis import strategies as s  # noqa: E402

import sqam_tools as st  # noqa: E402
from sqam_tools import _core  # noqa: E402

T_MIN, T_MAX = 1.0, 15.0
GIMBAL_COS_MIN = 1e-3
S = _core.Status
E = _core.Error

_special = s.sampled_from([math.nan, math.inf, -math.inf, math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-4, 0.0,
                           1e6, -1e6, 1e300, -1e300])
_eps = s.one_of(s.sampled_from([0.1, 2.0, 0.1 + 1e-12, 2.0 - 1e-12]), s.floats(0.1, 2.0))
_eps_bad = s.sampled_from([0.1 - 1e-9, 2.0 + 1e-9, 0.0, -1.0, 5.0, math.nan, math.inf])


@s.composite
def states(draw):
    """(q, q_dot, theta, theta_dot, q_t, theta_t): plausible values, fast or violent motion, then
    0..3 entries replaced by a special value (NaN, inf, +-pi/2 pitch, huge)."""
    fast = draw(s.booleans())
    vel = s.floats(-50.0, 50.0) if fast else s.floats(-2.0, 2.0)
    q = [draw(s.floats(-0.5, 0.5)), draw(s.floats(-0.5, 0.5)), draw(s.floats(0.3, 1.7))]
    q += [draw(s.floats(-1.2, 1.2)), draw(s.floats(-1.5, 1.5)), draw(s.floats(-math.pi, math.pi))]
    flat = q + [draw(vel) for _ in range(6)] + [draw(s.floats(-2.0, 2.0)) for _ in range(3)] \
        + [draw(vel) for _ in range(3)] + [draw(s.floats(-2.0, 2.0)) for _ in range(9)]
    for _ in range(draw(s.integers(0, 3))):
        flat[draw(s.integers(0, len(flat) - 1))] = draw(_special)
    if draw(s.integers(0, 5)) == 0:
        flat[4] = draw(s.sampled_from([math.pi / 2, -math.pi / 2, math.pi / 2 - 5e-4, -math.pi / 2 + 2e-3]))
    cuts = (0, 6, 12, 15, 18, 24, 27)
    return [np.array(flat[a:b], float) for a, b in zip(cuts[:-1], cuts[1:])]


@s.composite
def obstacles(draw):
    out = []
    for _ in range(draw(s.integers(0, 6))):
        a = [draw(s.one_of(s.floats(0.01, 1.0), s.sampled_from([1e-3, 3.0]))) for _ in range(3)]
        eps = [draw(_eps), draw(_eps)]
        c = [draw(s.floats(-1.2, 1.2)), draw(s.floats(-1.2, 1.2)), draw(s.floats(0.0, 2.0))]  # often on the robot
        rpy = [draw(s.floats(-math.pi, math.pi)) for _ in range(3)]
        out.append((st.Superquadric(a, eps), st.pose3(c, rpy)))
    return out


def _thrust_tol(c, out):
    """Allowance on [T_min, T_max]: 0 for the safe command (clamped exactly); else 1e-9 N plus 1e-9
    of the largest term of eq. 18 that cancels (T = A_T q_dot_d + T0; at a rate of 1e6 rad/s
    |T0| ~ 1e12 N and rounding alone leaves ~3e-4 N)."""
    if out["info"]["status"] not in (S.solved, S.solved_relaxed, S.iteration_limit, S.infeasible):
        return 0.0
    qp = c.qp()
    x = np.r_[out["q_dot_d"], out["theta_ddot_d"]]
    return 1e-9 * (1.0 + np.abs(qp["h"][:12]).max() + np.abs(qp["G"][:12] @ x).max())


def _check_rows(c, out):
    """status solved: every row of the step's QP holds at x (thrust rows hard, HOCBF rows of eq. 21)."""
    qp = c.qp()
    x = np.r_[out["q_dot_d"], out["theta_ddot_d"]]
    viol = qp["G"] @ x - qp["h"]
    scale = 1.0 + np.abs(qp["h"])
    return float(np.max(viol / scale)) if viol.size else -np.inf


@settings(max_examples=200, deadline=None)
@given(obs=obstacles(), steps=s.lists(states(), min_size=1, max_size=4), reset_first=s.booleans())
def test_fuzz_controller_step(am, obs, steps, reset_first):
    ctrl = st.Controller(am, obs)  # a fresh controller per example: failures reproduce alone
    ctrl.reset([0, 0, 1, 0, 0, 0])
    if reset_first:
        q, qd, th, thd = steps[0][:4]
        try:
            ctrl.reset(q, qd, th, thd)
        except ValueError as exc:  # a non-finite or gimbal-locked state is refused, naming why
            assert "non_finite" in str(exc) or "gimbal_lock" in str(exc), exc
    for q, qd, th, thd, q_t, th_t in steps:
        out = ctrl.step(q, qd, th, thd, q_t, th_t)
        T = np.asarray(out["thrust"])
        info = out["info"]
        status = info["status"]
        event(f"status {status}")  # pytest --hypothesis-show-statistics: the mix of outcomes
        assert np.all(np.isfinite(T)), (status, T)
        tol = _thrust_tol(ctrl, out)
        assert T.min() >= T_MIN - tol and T.max() <= T_MAX + tol, (status, T)
        for k in ("theta_d", "q_d", "q_dot_d", "theta_ddot_d", "tau", "d_hat"):
            assert np.all(np.isfinite(out[k])), (k, status)
        finite = all(np.all(np.isfinite(v)) for v in (q, qd, th, thd, q_t, th_t))
        if not finite:
            assert status == S.invalid_input and info["error"] == E.non_finite_input
            if np.all(np.isfinite(q[3:])):
                np.testing.assert_array_equal(T, ctrl.safe_thrust(q[3:]))
            continue
        if abs(math.cos(q[4])) < GIMBAL_COS_MIN:
            assert status == S.invalid_input and info["error"] == E.gimbal_lock
            np.testing.assert_array_equal(T, ctrl.safe_thrust(q[3:]))
            continue
        if status == S.invalid_input:
            # Finite but absurd (e.g. a rate of 1e300): the step overflows, says so and commands
            # the safe thrusts. Anything physically conceivable (|.| <= 1e6) must not end here.
            assert info["error"] != E.none
            np.testing.assert_array_equal(T, ctrl.safe_thrust(q[3:]))
            assert max(np.abs(v).max() for v in (q, qd, th, thd, q_t, th_t)) > 1e6, info["error"]
            continue
        assert info["error"] == E.none
        assert status in (S.solved, S.solved_relaxed, S.iteration_limit, S.infeasible), status
        if status == S.solved:
            assert _check_rows(ctrl, out) <= 1e-6
            assert info["slack"] == 0.0
        elif status == S.solved_relaxed:
            assert info["slack"] > 0.0 and info["relaxed_rows"] > 0


@settings(max_examples=60, deadline=None)
@given(a=s.lists(s.floats(0.01, 1.0), min_size=3, max_size=3), eps=s.lists(s.one_of(_eps, _eps_bad), min_size=2, max_size=2))
def test_fuzz_exponents_at_and_beyond_the_range_ends(am, a, eps):
    ok = all(0.1 <= e <= 2.0 for e in eps)
    if ok:
        sq = st.Superquadric(a, eps)
        c = st.Controller(am, obstacles=[(sq, st.pose3([0.0, 0.4, 1.0]))])
        c.reset([0, 0, 1, 0, 0, 0])
        out = c.step([0, 0, 1, 0, 0, 0], np.zeros(6), np.zeros(3), np.zeros(3), [0, 0, 1, 0, 0, 0], np.zeros(3))
        assert np.all(np.isfinite(out["thrust"]))
    else:
        with pytest.raises(ValueError, match="eps"):
            st.Superquadric(a, eps)


def test_thrust_rows_hold_next_to_huge_slack(am):
    """Found by the fuzz: dense_qp returned solved_relaxed with its hard thrust rows violated by
    6e-7 (as a distance; primal_tol 1e-10) next to a barrier slack of 1.5e6, so the commanded
    thrusts left [T_min, T_max] by 1.4e-5 N. dense_qp now refines its working-set point (the
    rows were formed from terms ~1e9 times larger than x), so the full QP's answer (barrier
    rows included) is used and its thrust rows hold to primal_tol; the controller no longer
    needs a thrust-row check with a thrust-only fallback."""
    R = np.array([[0.0707372, -0.57131699, -0.81767545], [0.99749499, 0.04051486, 0.05798533],
                  [0.0, -0.81972888, 0.57275174]])
    U, _, Vt = np.linalg.svd(R)
    pose = np.eye(4)
    pose[:3, :3] = U @ Vt
    pose[0, 3] = -0.4375
    c = st.Controller(am, [(st.Superquadric([1.0, 1.0, 0.01171875], [0.1, 0.1]), pose)])  # a plate through the robot
    c.reset([0, 0, 1, 0, 0, 0])
    out = c.step([0, 0, 1.25, 0.5, 0, 0], [0, 0, 13.0, 0, 0, 0], np.zeros(3), np.zeros(3), np.zeros(6), np.zeros(3))
    assert out["info"]["status"] == S.solved_relaxed
    T = np.asarray(out["thrust"])
    assert T.min() >= T_MIN - 1e-9 and T.max() <= T_MAX + 1e-9, T
    assert out["info"]["slack"] > 0 and out["info"]["relaxed_rows"] > 0
    # The command is the full QP's solution (the HOCBF rows took part), not a thrust-only one.
    qp = c.qp()
    G, h = np.asarray(qp["G"]), np.asarray(qp["h"])
    x = np.r_[out["q_dot_d"], out["theta_ddot_d"]]
    ref = st.solve_qp(np.diag(qp["P_diag"]), qp["q"], G, h, soft=qp["soft"], rho_linear=qp["rho_linear"],
                      rho_quadratic=qp["rho_quadratic"])
    assert ref.status == S.solved_relaxed
    np.testing.assert_allclose(x, ref.x, rtol=0, atol=1e-12 * (1 + np.abs(ref.x).max()))
    viol = (G[:12] @ x - h[:12]) / np.linalg.norm(G[:12], axis=1)
    assert viol.max() <= 1e-10, viol.max()
