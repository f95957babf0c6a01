"""The C++ 3D local planner (``_core.WholeBodyPlanner``, cpp/include/sqam/whole_body_planner.hpp)
against its reference, the Python one (``planner.whole_body``: WholeBodyPotential,
run_whole_body): the potential's value and derivatives on random states of the bundled 3D scenes
(~1e-9), the gradient against finite differences, whole runs (the same steps, states within
1e-6) and whole plans on window / hurdle / beam, and the errors of invalid inputs."""
from __future__ import annotations

import numpy as np
import pytest

import sqam_tools as st
from sqam_tools import _core
from sqam_tools.planner import plan
from sqam_tools.planner.local import local_settings
from sqam_tools.planner.plan3d import Planner3D, plan_3d
from sqam_tools.planner.whole_body import (CppWholeBody, PythonWholeBody, WholeBodyOptions, WholeBodyPotential,
                                           run_whole_body, whole_body_settings)
from sqam_tools.scenario import load_scenario

SCENES_3D = ("window", "hurdle", "beam")


def _close(a, b, tol=1e-9):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= tol * (1.0 + np.abs(b))))


def _scene(name, **settings):
    sc = load_scenario(name)
    am = st.AerialManipulator(str(sc.robot))
    s = local_settings(am.config, **settings)
    obstacles = [(o.sq3(), o.pose3()) for o in sc.obstacles]
    return sc, am, s, obstacles


@pytest.fixture(scope="module")
def reference_plans():
    """The plans of the three scenes with the Python local planner (the reference)."""
    return {n: plan(n, planner="3d", local_planner_3d=PythonWholeBody) for n in SCENES_3D}


def _states(p, rng, n=60):
    """States near the plan's path (perturbed samples): the proxy pairs are active there."""
    Z = np.c_[p.z_sys[:, :2], p.height, p.z_sys[:, 2:4], p.theta2, p.z_sys[:, 4]]
    Z = Z[rng.integers(0, len(Z), n)]
    return Z + rng.normal(size=Z.shape) * np.array([0.03, 0.03, 0.03, 0.1, 0.1, 0.1, 0.1])


@pytest.mark.parametrize("name", SCENES_3D)
def test_the_potential_agrees_with_the_reference_on_random_states(reference_plans, name):
    sc, am, s, obstacles = _scene(name, margin=float(reference_plans[name].info["margin_m"]))
    pot = WholeBodyPotential(am, s, obstacles)
    cpp = _core.WholeBodyPlanner(am.core, s, whole_body_settings(), [(sq.core, T) for sq, T in obstacles])
    rng = np.random.default_rng(19)
    active = 0
    for z in _states(reference_plans[name], rng):
        u = np.r_[pot.chain.eef(z)[:3] + rng.normal(size=3) * 0.05, rng.uniform(-np.pi, np.pi)]
        pairs = pot.proxies(z)  # both warm-started along the same sequence of states
        W, g, H, Hzu, dmin = pot.evaluate(z, u, pairs)
        e = cpp.evaluate(z, u)
        ii, jj, d, pa, nn = cpp.pairs()
        assert np.array_equal(ii, pairs[0]) and np.array_equal(jj, pairs[1])
        assert _close(d, pairs[2]) and _close(pa, pairs[3]) and _close(nn, pairs[4])
        assert _close(e["W"], W) and _close(e["grad"], g) and _close(e["hess"], H) and _close(e["hess_zu"], Hzu)
        assert e["min_distance"] == dmin or _close(e["min_distance"], dmin)
        assert _close(e["W"], e["W_px"] + e["W_tgt"] + e["W_post"])
        active += len(ii)
        W0 = cpp.evaluate(z, u, 0, False)["W"]
        assert _close(W0, pot.evaluate(z, u, pairs, 0)[0])
    assert active >= 20  # the states see the obstacles


def test_the_gradient_matches_finite_differences_of_w_with_re_solved_proxies():
    sc, am, s, obstacles = _scene("window", margin=0.1, d0=0.02)  # a smooth stiffness: differences resolve it
    cpp = _core.WholeBodyPlanner(am.core, s, whole_body_settings(), [(sq.core, T) for sq, T in obstacles])
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(40):
        z = np.array([-0.50, 0.05, 1.22, 0.1, -0.1, 0.05, 0.1]) + rng.normal(size=7) * [0.05, 0.05, 0.05, 0.1, 0.1, 0.05, 0.1]
        u = np.array([0.10, 0.0, 1.08, 0.0]) + rng.normal(size=4) * 0.05
        e = cpp.evaluate(z, u)
        if not (0.0 < e["min_distance"] < s.margin):
            continue
        gn = np.array([(cpp.evaluate(z + 1e-6 * v, u, 0)["W"] - cpp.evaluate(z - 1e-6 * v, u, 0)["W"]) / 2e-6
                       for v in np.eye(7)])
        assert np.allclose(e["grad"], gn, rtol=1e-4, atol=1e-4 * np.abs(e["grad"]).max())
        checked += 1
    assert checked >= 10


def _route(reference_plans, name):
    p = reference_plans[name]
    sc, am, s, obstacles = _scene(name, margin=float(p.info["margin_m"]))
    z0 = np.array([*sc.start[:2], sc.altitude, sc.start[2], sc.start[3], 0.0, sc.start[4]])
    return sc, am, s, obstacles, z0, p.u_via, p.s_via


@pytest.mark.parametrize("name", SCENES_3D)
def test_whole_runs_agree_with_the_reference(reference_plans, name):
    sc, am, s, obstacles, z0, u_via, s_via = _route(reference_plans, name)
    ref = run_whole_body(WholeBodyPotential(am, s, obstacles), z0, u_via, s_via)
    run = CppWholeBody(am, s, obstacles).run(z0, u_via, s_via)
    for k in ("steps", "settle_steps", "halvings", "levenberg", "evaluations", "path_samples", "status"):
        assert run.info[k] == ref.info[k], (k, run.info[k], ref.info[k])
    assert run.z.shape == ref.z.shape
    assert np.abs(run.z - ref.z).max() <= 1e-6
    assert np.abs(run.s - ref.s).max() <= 1e-9 and np.abs(run.u - ref.u).max() <= 1e-6
    assert abs(run.info["min_distance"] - ref.info["min_distance"]) <= 1e-6
    assert abs(run.info["final_gradient"] - ref.info["final_gradient"]) <= 1e-6
    # the end-effector of the samples: the C++ eef against the reference chain
    assert np.abs(CppWholeBody(am, s, obstacles).eef_many(run.z) - PythonWholeBody(am, s, obstacles).eef_many(run.z)).max() < 1e-12


@pytest.mark.parametrize("name", SCENES_3D)
def test_plans_with_the_cpp_local_planner_are_those_of_the_reference(reference_plans, name):
    ref = reference_plans[name]
    p = plan(name, planner="3d")  # the default: C++
    assert p.info["route_kind"] == ref.info["route_kind"] and p.info["route_tries"] == ref.info["route_tries"]
    assert p.metrics["reached"] == ref.metrics["reached"]
    assert abs(p.metrics["min_distance_m"] - ref.metrics["min_distance_m"]) <= 1e-6
    assert p.z_sys.shape == ref.z_sys.shape and np.abs(p.z_sys - ref.z_sys).max() <= 1e-6
    assert np.abs(p.height - ref.height).max() <= 1e-6 and np.abs(p.theta2 - ref.theta2).max() <= 1e-6


def test_invalid_inputs_name_the_field():
    sc, am, s, obstacles = _scene("window")
    obs = [(sq.core, T) for sq, T in obstacles]
    with pytest.raises(ValueError, match="whole_body.k_pitch"):
        whole_body_settings(WholeBodyOptions(k_pitch=-1.0))
    with pytest.raises(ValueError, match="whole_body.max_steps"):
        whole_body_settings(WholeBodyOptions(max_steps=0))
    bad = local_settings(am.config, margin=-1.0)
    with pytest.raises(ValueError, match="local_planner.margin"):
        _core.WholeBodyPlanner(am.core, bad, whole_body_settings(), obs)
    T = np.array(obs[0][1], float)
    T[0, 0] = 2.0
    with pytest.raises(ValueError, match=r"obstacle_poses\[0\]"):
        _core.WholeBodyPlanner(am.core, s, whole_body_settings(), [(obs[0][0], T)])
    assert _core.WholeBodyPlanner(am.core, s, whole_body_settings(), obs[:1] * 65).obstacle_count == 65  # no capacity (issue 21)
    cpp = _core.WholeBodyPlanner(am.core, s, whole_body_settings(), obs)
    z0 = np.array([*sc.start[:2], sc.altitude, sc.start[2], sc.start[3], 0.0, sc.start[4]])
    u = np.array([[-0.5, 0.0, 1.08, 0.0], [0.0, 0.0, 1.08, 0.0]])
    with pytest.raises(ValueError, match="s_via"):
        cpp.run(z0, u, np.array([0.5, 0.2]))
    with pytest.raises(ValueError, match="s_via"):
        cpp.run(z0, u, np.array([0.0, 0.5, 1.0]))
    with pytest.raises(ValueError, match="u_via"):
        cpp.run(z0, u[:, :3], np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="u_via"):
        cpp.run(z0, np.r_[u[:1], [[np.nan, 0.0, 1.0, 0.0]]], np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="z0"):
        cpp.run(np.r_[z0[:6], np.nan], u, np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="capacity"):
        cpp.run(z0, u, np.array([0.0, 1.0]), 1)
    with pytest.raises(ValueError, match="order"):
        cpp.evaluate(z0, u[0], 3)
    with pytest.raises(ValueError, match="z"):
        cpp.evaluate(z0[:5], u[0])


def test_plan_3d_takes_the_local_planner_hook():
    """local_planner= swaps the 3D local planner (the hook the benchmark and the tests use)."""
    calls = []

    class Spy(PythonWholeBody):
        def run(self, z0, u_via, s_via):
            calls.append(len(u_via))
            return super().run(z0, u_via, s_via)

    p = plan_3d(load_scenario("hurdle"), local_planner=Spy, compute_metrics=False)
    assert calls and p.info["status"] == "solved"
    assert Planner3D.attempt.__doc__ and "local planner" in Planner3D.attempt.__doc__
