#!/usr/bin/env python3
"""Closed-loop logs of the simulator's two loops, saved to compare two builds (not a test: a tool
to show that a refactoring of the simulator leaves the closed-loop results unchanged, or by how
much floating-point reordering moves them).

    PYTHONPATH=<tree A> python benchmarks/closed_loop_fingerprint.py save before.npz
    PYTHONPATH=<tree B> python benchmarks/closed_loop_fingerprint.py save after.npz
    python benchmarks/closed_loop_fingerprint.py compare before.npz after.npz

Cases: the bundled missions (``mission.run(name, settle=1.0)``, the safety loop with its
governor and feed-forward), the fault flights of ``faults.flight`` (delay, dropout, rotor, stuck
servo, an obstacle appearing late) and DOB-only runs of ``model.simulate`` (arm motion, fan gust,
mass/inertia error, noise; a measurement delay). The timing columns (wall clock) are not saved.
``compare`` prints, per case and log column, the max |b - a| and max |b - a| / max(|a|, tiny),
and exits 1 when a column differs in shape or beyond --rtol (default 0: bit-identical).
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np

SKIP = {"timing_ns", "sim_wall"}
MISSIONS = ("lab", "corners", "pillars", "shelf", "table", "tree", "window")


def _cases(missions):
    from sqam_tools import faults, mission, model

    for name in missions:
        yield f"mission:{name}", lambda name=name: mission.run(name, settle=1.0).log
    for label, fault, appear in (("delay", {"measurement_delay": 0.02}, None),
                                 ("dropout", {"dropout_start": 1.0, "dropout_duration": 0.3}, None),
                                 ("rotor", {"rotor_fault_index": 2, "rotor_fault_time": 1.0,
                                            "rotor_fault_efficiency": 0.5}, None),
                                 ("servo", {"servo_stuck_index": 0, "servo_stuck_time": 1.0}, None),
                                 ("appear", {}, 2.2),
                                 ("noise", {"noise_position": 1e-3, "noise_attitude": 1e-3,
                                            "noise_velocity": 1e-3, "noise_rate": 1e-3}, None)):
        yield f"safety:{label}", lambda f=fault, a=appear: _safety_log(faults, f, a)
    hover = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    th_d = lambda t: np.array([0.3 * math.sin(0.8 * t), 0.1 * math.sin(1.3 * t), 1.0 + 0.3 * math.sin(1.1 * t)])
    scen = {"gust_peak": 1.5, "gust_start": 2.0, "gust_duration": 4.0, "gust_rise": 0.5, "gust_direction": [1, 0.5, 0],
            "mass_error": 0.05, "inertia_error": [0.1, 0.1, 0.1], "noise_position": 1e-4, "noise_attitude": 1e-4}
    am = model.AerialManipulator()
    yield "dob:gust_arm", lambda: model.simulate(am, duration=8.0, q_d=hover, theta_d=th_d, scenario=scen)
    yield "dob:no_dob", lambda: model.simulate(am, duration=3.0, q_d=hover, theta_d=th_d, scenario=scen, use_dob=False)
    target = np.array([0.1, -0.1, 1.2, 0.0, 0.0, 3.0])  # yaw beyond pi: the unwrap
    yield "dob:step_yaw", lambda: model.simulate(am, duration=6.0, q_d=lambda t: hover if t < 0.5 else target,
                                                 scenario={"measurement_delay": 0.01, "noise_rate": 1e-3})


def _safety_log(faults, fault, appear):
    """faults.flight's closed loop (3 s), returning the log (faults.flight returns figures only)."""
    from sqam_tools.control import simulate_controlled
    from sqam_tools.model import AerialManipulator

    dt = 1e-3
    t = np.arange(int(round(3.0 / dt))) * dt
    q_t, th_t = faults.targets(t)
    am = AerialManipulator()
    box, sphere = faults.scene(am)
    obstacles = [box] if appear is None else [box, sphere]
    sc = {"seed": 1, **fault}
    return simulate_controlled(am, duration=3.0, q_t=q_t, theta_t=th_t, obstacles=obstacles, q0=[0, 0, 1, 0, 0, 0],
                               scenario=sc, appear_times=None if appear is None else [0.0, appear])


def save(path, missions):
    out = {}
    for name, fn in _cases(missions):
        log = fn()
        for k, v in log.items():
            if k in SKIP or not isinstance(v, np.ndarray) or v.dtype == object:
                continue
            out[f"{name}/{k}"] = v
        print(f"{name}: {len(log)} columns", flush=True)
    np.savez_compressed(path, **out)


def compare(a_path, b_path, rtol):
    a, b = np.load(a_path), np.load(b_path)
    bad = 0
    for k in sorted(set(a.files) | set(b.files)):
        if k not in a.files or k not in b.files:
            print(f"{k}: only in {'after' if k in b.files else 'before'}")
            continue
        x, y = a[k], b[k]
        if x.shape != y.shape:
            print(f"{k}: shape {x.shape} vs {y.shape}")
            bad += 1
            continue
        if x.size == 0 or np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
            continue
        xf, yf = x.astype(float), y.astype(float)
        d = np.abs(yf - xf)
        rel = d / np.maximum(np.abs(xf), 1e-300)
        print(f"{k}: differs in {np.count_nonzero(d)} of {d.size}: max abs {np.nanmax(d):.3e}, "
              f"max rel {np.nanmax(rel):.3e}, max abs / max|a| {np.nanmax(d) / max(np.nanmax(np.abs(xf)), 1e-300):.3e}")
        if not np.nanmax(d) <= rtol * max(np.nanmax(np.abs(xf)), 1e-300):
            bad += 1
    print("identical" if bad == 0 and all(np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f")
                                          for k in a.files if k in b.files) else f"{bad} column(s) beyond rtol")
    return 1 if bad else 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("save")
    s.add_argument("out")
    s.add_argument("--missions", default=",".join(MISSIONS))
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    c.add_argument("--rtol", type=float, default=0.0)
    args = ap.parse_args(argv)
    if args.cmd == "save":
        save(args.out, [m for m in args.missions.split(",") if m])
        return 0
    return compare(args.a, args.b, args.rtol)


if __name__ == "__main__":
    sys.exit(main())
