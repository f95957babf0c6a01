"""Flights on generated scenes (sqam_tools.scenes), the paper's timing beside the feasible one.

Run (after installing the package into a venv)::

    python benchmarks/generated_flights.py                    # 20 scenes, no disturbance
    python benchmarks/generated_flights.py --scenes 20 --disturbance --json out/flights.json

Scene i is family KINDS[i % 4] with seed i // 4 + seed0 (``--kinds``: only those families). Each
scene is flown twice by
``sqam_tools.mission.run`` (same seed): ``timing='paper'`` (eq. 11's s = t / T_d) and
``timing='feasible'`` (TOPP-RA within the robot file's timing: limits). Per flight: the max
tracking error |p - p_t| against the flown (timed) targets, the min thrust margin to either
vehicle limit (flight) and of the timed plan, the peak yaw rate of the plan and the flight,
whether the task completed, the mission duration and how long the targets' time governor held
it back (``wait``: the flight's extra seconds). A scene that the pre-flight check refuses
(mission.PreflightRefused) is a row ``refused``. Prints one row per flight and the
medians / worst values per timing. A measurement, not a test.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sqam_tools import mission, scenes

FIELDS = ("max_tracking_error_m", "flight_thrust_margin_N", "plan_thrust_margin_N", "plan_peak_yaw_rate_radps",
          "flight_peak_yaw_rate_radps", "mission_duration_s", "task_completed", "min_h", "control_lost_at_s")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--seed0", type=int, default=100)
    ap.add_argument("--disturbance", action="store_true", help="the generator's gust / wind / mismatch / latency block")
    ap.add_argument("--timings", default="paper,feasible")
    ap.add_argument("--kinds", default=",".join(scenes.KINDS),
                    help="fly only these families (scene i is still KINDS[i %% 4] with seed seed0 + i // 4)")
    ap.add_argument("--json", help="write every flight's figures here")
    args = ap.parse_args(argv)
    timings = args.timings.split(",")
    rows = []
    print(f"{'scene':<16} {'timing':<9} {'max err [m]':>11} {'margin [N]':>10} {'plan margin':>11} "
          f"{'yaw rate plan/flight':>20} {'duration':>8} {'wait':>5}  done")
    kinds = args.kinds.split(",")
    for k in kinds:
        if k not in scenes.KINDS:
            ap.error(f"--kinds: {k!r} is not a family ({', '.join(scenes.KINDS)})")
    for i in range(args.scenes):
        kind = scenes.KINDS[i % len(scenes.KINDS)]
        if kind not in kinds:
            continue
        sc = scenes.generate(kind, args.seed0 + i // len(scenes.KINDS), disturbance=args.disturbance)
        for timing in timings:
            try:
                s = mission.run(sc, timing=timing).summary
            except mission.PreflightRefused as exc:
                rows.append({"scene": sc.name, "timing": timing, "refused": str(exc)})
                print(f"{sc.name:<16} {timing:<9} refused: {exc}", flush=True)
                continue
            row = {"scene": sc.name, "timing": timing, **{k: s[k] for k in FIELDS},
                   "wait_s": s["governor"].get("extra_s", 0.0), "min_distance_m": s["min_distance_m"]}
            rows.append(row)
            print(f"{sc.name:<16} {timing:<9} {row['max_tracking_error_m']:11.3f} {row['flight_thrust_margin_N']:10.2f} "
                  f"{row['plan_thrust_margin_N']:11.2f} {row['plan_peak_yaw_rate_radps']:9.2f} / "
                  f"{row['flight_peak_yaw_rate_radps']:<8.2f} {row['mission_duration_s']:8.1f} {row['wait_s']:5.1f}  "
                  f"{row['task_completed']}",
                  flush=True)
    print()
    for timing in timings:
        refused = sum("refused" in x for x in rows if x["timing"] == timing)
        r = [x for x in rows if x["timing"] == timing and "refused" not in x]
        if not r:
            print(f"{timing:<9}: every scene refused ({refused})")
            continue
        err = np.array([x["max_tracking_error_m"] for x in r])
        mar = np.array([x["flight_thrust_margin_N"] for x in r])
        dur = np.array([x["mission_duration_s"] for x in r])
        print(f"{timing:<9}: max tracking error median {np.median(err):.3f} m, worst {err.max():.3f} m; "
              f"thrust margin median {np.median(mar):.2f} N, worst {mar.min():.2f} N "
              f"({int(np.sum(mar < 1.4))} of {len(r)} within 10 % of the range); duration median {np.median(dur):.1f} s; "
              f"completed {sum(bool(x['task_completed']) for x in r)}/{len(r)} flown, {refused} refused; "
              f"lost {sum(x['control_lost_at_s'] is not None for x in r)}; min h {min(x['min_h'] for x in r):.3f}; "
              f"min distance {min(x['min_distance_m'] for x in r):.3f} m; waited median "
              f"{np.median([x['wait_s'] for x in r]):.1f} s")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
