"""Benchmark of the aerial-manipulator inner loop and closed-loop simulation.

Run (after installing the package, from outside the source tree):

    python benchmarks/bench_model.py            # full run
    python benchmarks/bench_model.py --quick    # fewer samples

Prints, beside the numpy reference (sqam_tools.reference) in the same run:
- inner-loop step (DOB of eq. 15 + allocation T = B^-1 tau): p50 / p99 / max per step. The C++
  side is timed inside C++ (_core.bench_inner_loop, one steady_clock pair per step, so the
  figures include ~20-30 ns of clock overhead, printed too); goal <= 1 us median.
- plant + inner loop real-time factor (wall clock, and thread CPU time, which is less sensitive
  to other processes on a shared machine) for a 1 kHz controller (one C++ call, logs included;
  plant RK4 with plant.substeps per period and the exact rotor lag, arm reaction, motors,
  servos, a fan gust and a moving arm); goal >= 500x.

Before/after in one run (e.g. issue 3's plant speed work): install the older tree elsewhere,
    pip install --no-build-isolation --no-deps --target /tmp/base-site <older tree>
    python benchmarks/bench_model.py --quick --baseline /tmp/base-site [--rounds 5]
then, after the usual report, the closed loop of both installations runs alternately in
subprocesses (PYTHONPATH=/tmp/base-site for the baseline) and the medians over the rounds and
their ratio are printed.
Timing never decides a test; this script only reports.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

import sqam_tools as st
from sqam_tools import _core
from sqam_tools import reference as ref


def stats(ns):
    ns = np.asarray(ns)
    return np.median(ns), np.percentile(ns, 99), ns.max()


def ref_closed_loop(am_ref, duration, scen, theta_d):
    """The same closed loop written with the numpy reference (DOB + RK4 on plant_derivative)."""
    dt = 1.0 / am_ref.rate_hz
    sub = am_ref.plant_cfg["substeps"]
    h = dt / sub
    ctrl = ref.DobController(am_ref)
    q0 = np.array([0, 0, 1.0, 0, 0, 0])
    ctrl.reset(q0, np.zeros(6))
    x = np.zeros(25)
    x[2] = 1.0
    x[6] = 1.0
    x[19:] = am_ref.thrusts(np.zeros(3), am_ref.gravity())
    t = 0.0
    for k in range(int(round(duration / dt))):
        R = ref.model._quat_R(x[6:10])
        phi = np.array([math.atan2(R[2, 1], R[2, 2]), math.asin(-R[2, 0]), math.atan2(R[1, 0], R[0, 0])])
        Qinv = np.linalg.inv(ref.euler_rate_matrix(phi))
        q, qd = np.concatenate([x[:3], phi]), np.concatenate([x[3:6], Qinv @ x[10:13]])
        _, T, _ = ctrl.step(q, qd, q0, np.zeros(6), dt)
        th = theta_d(t)
        for _ in range(sub):
            f = lambda xx, tt: ref.plant_derivative(am_ref, scen, xx, T, th, tt)
            k1 = f(x, t)
            k2 = f(x + 0.5 * h * k1, t + 0.5 * h)
            k3 = f(x + 0.5 * h * k2, t + 0.5 * h)
            k4 = f(x + h * k3, t + h)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            x[6:10] /= np.linalg.norm(x[6:10])
            t += h
    return x


SCENARIO = {"gust_peak": 4.0, "gust_start": 1.0, "gust_duration": 3.0, "gust_direction": [1, 0.5, 0],
            "mass_error": 0.05, "inertia_error": [0.1, 0.1, 0.1]}
HOVER = np.array([0, 0, 1.0, 0, 0, 0])


def theta_d(t):
    return np.array([1.2 * math.sin(0.8 * t), 0.5 * math.sin(1.3 * t), 1.0 * math.sin(1.1 * t)])


def time_closed_loop(am, duration, runs):
    """Wall and thread-CPU seconds of `runs` C++ closed loops of `duration` s (logs included)."""
    n = int(duration * 1000)
    Th = np.array([theta_d(k * 1e-3) for k in range(n)])
    Q, Qd = np.tile(HOVER, (n, 1)), np.zeros((n, 6))
    walls, cpus = [], []
    for _ in range(runs):
        plant = _core.Plant(am.core, st.model.scenario_from(SCENARIO))
        s = _core.PlantState()
        s.p = HOVER[:3]
        s.thrust = plant.hover_thrust(np.zeros(3))
        plant.reset(s)
        c = _core.DobController(am.core)
        c.reset(HOVER, np.zeros(6))
        t0, c0 = time.perf_counter(), time.thread_time()
        _core.run_dob_loop(plant, c, Q, Qd, Th)  # the C++ loop runs on this thread
        walls.append(time.perf_counter() - t0)
        cpus.append(time.thread_time() - c0)
    return walls, cpus


def compare_with_baseline(site, duration, runs, rounds):
    """Closed loop of this installation and of the one in `site`, alternately in subprocesses."""
    def one(pythonpath):
        env = dict(os.environ)
        if pythonpath:
            env["PYTHONPATH"] = pythonpath + os.pathsep + env.get("PYTHONPATH", "")
        out = subprocess.run([sys.executable, os.path.abspath(__file__), "--closed-loop-json", str(duration), str(runs)],
                             env=env, check=True, capture_output=True, text=True, cwd="/").stdout
        return json.loads(out.strip().splitlines()[-1])
    res = {"baseline": [], "this": []}
    for _ in range(rounds):
        res["baseline"].append(one(site))
        res["this"].append(one(None))
    print(f"before/after, closed loop ({duration:.0f} s simulated, median of {runs} runs per round, {rounds} alternating rounds)")
    med = {}
    for name, rr in res.items():
        wall = float(np.median([duration / np.median(r["wall"]) for r in rr]))
        cpu = float(np.median([duration / np.median(r["cpu"]) for r in rr]))
        med[name] = (wall, cpu)
        where = site if name == "baseline" else rr[0]["module"]
        print(f"  {name:8s}: real-time factor {wall:7.0f}x wall, {cpu:7.0f}x thread-CPU   ({where})")
    print(f"  ratio this / baseline: {med['this'][0] / med['baseline'][0]:.2f} wall, {med['this'][1] / med['baseline'][1]:.2f} thread-CPU")


def main():
    if len(sys.argv) == 4 and sys.argv[1] == "--closed-loop-json":  # subprocess of --baseline
        walls, cpus = time_closed_loop(st.AerialManipulator(), float(sys.argv[2]), int(sys.argv[3]))
        print(json.dumps({"wall": walls, "cpu": cpus, "module": os.path.dirname(st.__file__)}))
        return
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--baseline", metavar="SITE_DIR", help="directory holding an older sqam_tools to compare the closed loop with")
    ap.add_argument("--rounds", type=int, default=5, help="alternating rounds of --baseline (default 5)")
    args = ap.parse_args()
    n_cpp = 20000 if args.quick else 200000
    n_ref = 300 if args.quick else 2000

    am = st.AerialManipulator()
    am_ref = ref.AerialManipulator(am.config)
    ctrl = _core.DobController(am.core)

    # ---- inner loop
    _core.bench_inner_loop(ctrl, 2000)  # warm-up
    c50, c99, cmax = stats(_core.bench_inner_loop(ctrl, n_cpp))
    o50, _, _ = stats(_core.bench_clock_overhead(10000))
    rctrl = ref.DobController(am_ref)
    q = np.array([0, 0, 1.0, 0, 0, 0])
    rctrl.reset(q, np.zeros(6))
    ts = []
    for k in range(n_ref):
        qd = q.copy()
        qd[0] = 0.05 * math.sin(1e-3 * k)
        t0 = time.perf_counter_ns()
        rctrl.step(q, np.zeros(6), qd, np.zeros(6), rctrl.dt)
        ts.append(time.perf_counter_ns() - t0)
    r50, r99, rmax = stats(ts)
    print("inner-loop step (DOB eq. 15 + allocation), per step")
    print(f"  C++   : p50 {c50:8.0f} ns   p99 {c99:8.0f} ns   max {cmax:9.0f} ns   (n = {n_cpp}, clock overhead p50 {o50:.0f} ns)")
    print(f"  numpy : p50 {r50:8.0f} ns   p99 {r99:8.0f} ns   max {rmax:9.0f} ns   (n = {n_ref})")
    print(f"  ratio numpy / C++ (p50): {r50 / c50:.0f}x    goal C++ p50 <= 1000 ns: {'met' if c50 <= 1000 else 'NOT met'}")

    # ---- closed loop
    scen = SCENARIO
    duration = 5.0 if args.quick else 20.0
    walls, cpus = time_closed_loop(am, duration, 3 if args.quick else 7)
    rtf_cpp = duration / np.median(walls)
    rtf_cpu = duration / np.median(cpus)
    d_ref = 0.1 if args.quick else 0.3
    t0 = time.perf_counter()
    ref_closed_loop(am_ref, d_ref, scen, theta_d)
    rtf_ref = d_ref / (time.perf_counter() - t0)
    sub = am.config["plant"]["substeps"]
    print(f"plant + inner loop, 1 kHz controller, RK4 x{sub} per period (plant at {sub} kHz, rotor lag exact)")
    print(f"  C++   : real-time factor {rtf_cpp:9.0f}x wall, {rtf_cpu:.0f}x thread-CPU   ({duration:.0f} s simulated, median of {len(walls)} runs, logs included)")
    print(f"  numpy : real-time factor {rtf_ref:9.3f}x   ({d_ref} s simulated)")
    print(f"  ratio C++ / numpy: {rtf_cpp / rtf_ref:.0f}x    goal C++ >= 500x: {'met' if rtf_cpp >= 500 else 'NOT met'}")
    if args.baseline:
        compare_with_baseline(args.baseline, duration, 3 if args.quick else 7, args.rounds)


if __name__ == "__main__":
    main()
