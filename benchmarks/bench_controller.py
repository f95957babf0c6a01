"""Benchmark: the full safety-critical control step (Controller::step) against its numpy + OSQP
reference (sqam_tools.reference.control.step) in the same run.

Run (after installing the package into a venv that has qpsolvers and osqp)::

    python benchmarks/bench_controller.py                        # 3 and 20 obstacles, 20000 steps
    python benchmarks/bench_controller.py --obstacles 3 20 --steps 50000 --ref-steps 50 --solver osqp

Scene: the paper's cuboid (0.4 x 0.31 x 1.03 m, eps = 0.1) repeated; the first three ring the
robot at 0.9-1.1 m (all 8 x 3 = 24 pairs in range and in the QP), further ones stand 3-10 m away
(their pairs are evaluated or skipped by the documented d_skip rule; --no-skip forces all 8 m
pairs into the QP: 20 obstacles -> 160 pairs). Motion: a synthetic sway near hover (x and yaw
sinusoids, arm joint 1 swinging +-0.6 rad) with the target offset in y, so the QP works every step.
``--scene N`` adds a row: the 3 ringing cuboids inside a scene of N SQs (the others 3-40 m away,
seeded), flown by the controller's scene selection (docs/controller.md "Scenes"), its p99 against
the 3-obstacle row's (C++ only: the reference is not timed on it; benchmarks/bench_scene.cpp is
the C++ benchmark of the same, with thread CPU time).

Timing. sqam: per step, steady_clock around Controller::step inside C++ (``bench_controller``),
with the per-phase split the step itself reports (proxies / assembly / QP / inner loop).
Reference: wall time of one numpy + qpsolvers step in Python (all pairs, cold proxies from the
C++ kernel through python/tests/parity.py, as before the layering split), on a sample of the same states; its ratio to the C++ median is printed. Goals (2-core machine, idle):
3 obstacles <= 10 us median, 20 obstacles <= 40 us. Figures are p50 / p99 / max over all steps;
a loaded machine inflates them (run it idle).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import sqam_tools as st
from sqam_tools import _core
from sqam_tools.reference import control as refc
from sqam_tools.reference.model import AerialManipulator as RefAM

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python" / "tests"))
from parity import cpp_critical_proxy  # noqa: E402  (the adapter stays out of the product)


def scene(n_obs):
    out = []
    for j in range(n_obs):
        if j < 3:
            ang, r = 2 * np.pi * j / 3 + 0.3, 0.9 + 0.1 * j
        else:
            ang, r = 2 * np.pi * j / max(1, n_obs - 3), 3.0 + 0.35 * (j - 3)
        out.append((st.Superquadric([0.2, 0.155, 0.515], [0.1, 0.1]),
                    st.pose3([r * np.cos(ang), r * np.sin(ang), 1.0], (0, 0, ang))))
    return out


def far_scene(n, seed=1):
    """scene(3) among n - 3 random SQs 3-40 m from the hover point."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n - 3:
        c = np.array([rng.uniform(-40, 40), rng.uniform(-40, 40), rng.uniform(-3, 5)])
        if np.linalg.norm(c - [0, 0, 1]) < 3.0:
            continue
        out.append((st.Superquadric(rng.uniform(0.08, 0.6, 3), rng.uniform(0.1, 1.0, 2)),
                    st.pose3(c, rng.uniform(-0.5, 0.5, 3))))
    return out[: (n - 3) // 2] + scene(3) + out[(n - 3) // 2:]


def scene_row(am, n, steps, safety, p99_3):
    ctrl = st.Controller(am, far_scene(n), safety=safety)
    ns = _core.bench_controller(ctrl.core, steps, 0.3)
    p50, p99, mx = pct(ns[:, 4])
    print(f"{f'3 in a {n}-SQ scene':>22} | {'':>5} {'':>4} | {p50:>9.2f} / {p99:>8.2f} / {mx:>8.1f}      | "
          f"proxies (with the selection) p50 {np.percentile(ns[:, 0], 50) / 1e3:.2f} us; p99 / 3-obstacle p99 "
          f"{p99 / p99_3:.2f}")


def pct(ns):
    ns = np.asarray(ns, float) / 1e3
    return np.percentile(ns, 50), np.percentile(ns, 99), ns.max()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--obstacles", type=int, nargs="+", default=[3, 20])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--ref-steps", type=int, default=20, help="reference steps timed per scene")
    ap.add_argument("--solver", default="osqp", help="qpsolvers backend of the reference (osqp, daqp, quadprog)")
    ap.add_argument("--no-skip", action="store_true", help="disable pair skipping (every pair in the QP)")
    ap.add_argument("--scene", type=int, default=0, metavar="N",
                    help="also time the 3 cuboids inside an N-SQ scene (the controller's per-step selection)")
    ap.add_argument("--safety", nargs="*", default=[], metavar="KEY=VALUE",
                    help="SafetySettings overrides, e.g. ref_speed_max=inf (the unbounded reference of older versions)")
    a = ap.parse_args()
    overrides = {}
    for kv in a.safety:
        k, v = kv.split("=", 1)
        overrides[k] = v.lower() in ("1", "true") if v.lower() in ("0", "1", "true", "false") else float(v)
    am = st.AerialManipulator()
    ref_am = RefAM(am.config)
    robot = am.robot_superquadrics()
    print(f"{'scene':>22} | {'pairs':>5} {'rows':>4} | {'C++ step p50 / p99 / max [us]':>30} | "
          f"{'proxies':>7} {'assembly':>8} {'QP':>6} {'inner':>6} [us p50] | {'ref p50 [us]':>12} {'ratio':>7}")
    p99_3 = None
    for n_obs in a.obstacles:
        obs = scene(n_obs)
        ctrl = st.Controller(am, obs, safety={"skip_far_pairs": not a.no_skip, **overrides})
        ns = _core.bench_controller(ctrl.core, a.steps, 0.3)
        p50, p99, mx = pct(ns[:, 4])
        p99_3 = p99 if n_obs == 3 else p99_3
        phases = [np.percentile(ns[:, k], 50) / 1e3 for k in range(4)]
        # Rows / pairs of a representative step, and the states for the reference.
        q = np.array([0.1, 0, 1, 0, 0, 0.05])
        ctrl.reset(q)
        out = ctrl.step(q, np.r_[0.2, 0, 0, 0, 0, 0.1], np.r_[0.3, 0, 0], np.r_[0.5, 0, 0], np.r_[0, 0.3, 1, 0, 0, 0], np.zeros(3))
        info = out["info"]
        ref_ns = []
        ref_failed = 0
        rng = np.random.default_rng(0)
        for _ in range(a.ref_steps):
            qq = q + np.r_[rng.uniform(-0.05, 0.05, 3), 0, 0, rng.uniform(-0.05, 0.05)]
            t0 = time.perf_counter_ns()
            try:
                refc.step(None, obs, q=qq, q_dot=np.r_[0.2, 0, 0, 0, 0, 0.1], theta=np.r_[0.3, 0, 0], theta_dot=np.r_[0.5, 0, 0],
                          q_t=np.r_[0, 0.3, 1, 0, 0, 0], theta_t=np.zeros(3), q_d=qq, theta_d=np.r_[0.3, 0, 0],
                          theta_dot_d=np.zeros(3), d_hat=np.zeros(6), solver=a.solver, model=ref_am, robot_sqs=robot,
                          proxy=cpp_critical_proxy)
            except RuntimeError:  # the reference solver gave up (OSQP at 1e-12 on the larger QPs): not timed
                ref_failed += 1
                continue
            ref_ns.append(time.perf_counter_ns() - t0)
        if ref_failed:
            print(f"  ({ref_failed}/{a.ref_steps} reference steps failed in {a.solver} and are not timed)")
        if not ref_ns:
            ref_ns = [float("nan")]
        r50 = np.percentile(ref_ns, 50) / 1e3
        name = f"{n_obs} obstacles{' (no skip)' if a.no_skip else ''}"
        print(f"{name:>22} | {info['pairs_evaluated']:>5} {info['barrier_rows'] + 12:>4} | "
              f"{p50:>9.2f} / {p99:>8.2f} / {mx:>8.1f}      | "
              f"{phases[0]:>7.2f} {phases[1]:>8.2f} {phases[2]:>6.2f} {phases[3]:>6.2f}          | "
              f"{r50:>12.0f} {r50 / p50:>7.0f}x")
    if a.scene:
        scene_row(am, a.scene, a.steps, {"skip_far_pairs": not a.no_skip, **overrides}, p99_3 or float("nan"))
    print("goal: 3 obstacles <= 10 us p50, 20 obstacles <= 40 us p50 (timed in C++; reference = numpy + "
          f"{a.solver} through qpsolvers, all pairs, in Python)")


if __name__ == "__main__":
    main()
