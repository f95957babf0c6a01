"""Fly the paper's object-picking mission (sec. 6) on the bundled lab scenario from Python.

    python examples/run_lab.py [--scenario lab] [--out out/example] [--settle 5] [--seed 1]

The same as ``sqam run config/scenarios/lab.yaml --out DIR``: ``sqam_tools.run`` plans the
whole-body path, flies take-off, arm deployment, the plan, the ring pass, the grasp ascent and
the return on the safety-critical closed loop (one C++ call), and checks the flight
independently; ``sqam_tools.mission.save`` writes trajectory.npz, summary.json and the Fig. 7 /
Fig. 8 figures.
"""
from __future__ import annotations

import argparse
import sys

import sqam_tools
from sqam_tools.mission import save


def main(argv=None):
    """Run the mission; returns the sqam_tools.MissionResult (its .summary, a MissionSummary, is the
    CLI's summary.json)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="lab", help="bundled name or YAML path")
    ap.add_argument("--out", default="out/example", help="output directory")
    ap.add_argument("--settle", type=float, default=5.0, help="final hold [s]")
    ap.add_argument("--seed", type=int, default=1, help="noise seed")
    ap.add_argument("--pose-every", type=int, default=10, help="body poses saved every N control periods")
    args = ap.parse_args(argv)

    result = sqam_tools.run(args.scenario, settle=args.settle, seed=args.seed, progress=print)
    s = result.summary
    files = save(result, args.out, every=args.pose_every)
    print(f"{s.scenario}: safe {s.safe}, ring passed {s.ring_passed}, returned {s.returned} "
          f"({100 * s.return_error_m:.2f} cm)")
    print(f"  min h_co {s.min_h:.3f}, min distance {s.min_distance_m:.4f} m, thrusts "
          f"[{s.thrust_min_N:.2f}, {s.thrust_max_N:.2f}] N, max tracking error {s.max_tracking_error_m:.3f} m")
    for phase in s.phases:
        print(f"  {phase['name']:<9} {phase['t0']:6.1f} - {phase['t1']:6.1f} s")
    print("  wrote " + ", ".join(files.values()))
    return result


if __name__ == "__main__":
    sys.exit(0 if main().summary.task_completed else 1)
