"""Unsafe runs of a sweep before / after the robust barrier and the supervisor (issue 13, items 4-5).

    python benchmarks/robust_sweep.py [--scenario lab] [--seed0 500] [--runs 30] [--workers 2]

Flies the same `sqam sweep` draws twice in one session: 'before' emulates the previous
controller (fixed margin a_d = 0.5 as a norm bound, no observer-error bound, supervisor off) and
'after' is today's defaults. Prints per variant the unsafe runs (h_co < 0, independent distance
< 0, or control lost), the stopped runs and whether they held safely (drift <= 0.5 m, no contact),
and the run table of every run that differs. A script, not a test: it takes minutes.
"""
from __future__ import annotations

import argparse
import json
import time

from sqam_tools import sweep

BEFORE = {"disturbance_bound": 0.5, "disturbance_rate_trans": 0.0, "disturbance_rate_rot": 0.0,
          "dob_initial_error_trans": 0.0, "dob_initial_error_rot": 0.0, "supervisor_enabled": False}
VARIANTS = {"before": BEFORE, "after": {}}


def unsafe(r: dict) -> bool:
    return r["outcome"] == "flown" and not (r["h_nonneg"] and r["min_distance_m"] > 0 and r["thrust_ok"]
                                            and r["safe"] is not None and (r["safe"] or r["stopped"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="lab")
    ap.add_argument("--seed0", type=int, default=500)
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--only", type=int, nargs="*", default=None, help="run indices (default: 0..runs-1)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument("--variant", choices=("both", *VARIANTS), default="both", help="fly one variant only")
    a = ap.parse_args()
    raw, ranges, name = sweep.prepare(a.scenario)
    idx = a.only if a.only else list(range(a.runs))
    table = {}
    variants = VARIANTS if a.variant == "both" else {a.variant: VARIANTS[a.variant]}
    for var, safety in variants.items():
        rows = []
        t0 = time.perf_counter()
        sweep.execute(sweep.jobs_for(raw, ranges, a.seed0, idx, safety=safety or None), rows.append, a.workers)
        rows.sort(key=lambda r: r["run"])
        table[var] = rows
        bad = [r["run"] for r in rows if unsafe(r)]
        stopped = [r for r in rows if r.get("stopped")]
        print(f"{var:>6}: {len(rows)} runs in {time.perf_counter() - t0:.0f} s; unsafe {len(bad)} {bad}; "
              f"min h < 0 in {sum(not r['h_nonneg'] for r in rows if r['outcome'] == 'flown')}; "
              f"contact in {sum(r['min_distance_m'] <= 0 for r in rows if r['outcome'] == 'flown')}; "
              f"stopped {len(stopped)} (held safely {sum(bool(r['held_safely']) for r in stopped)}); "
              f"task completed {sum(bool(r['task_completed']) for r in rows)}")
    print("run  variant  safe stopped reason            drift_m  min_h     min_dist_m  max_track_m  ring  returned")
    for k, run in enumerate(idx):
        rs = [table[v][k] for v in variants]
        for v, r in zip(variants, rs):
            print(f"{run:>3}  {v:<7}  {str(r['safe']):<5} {str(r.get('stopped')):<7} {r.get('hold_reason') or '-':<17} "
                  f"{r.get('hold_drift_m') or 0.0:7.3f}  {r['min_h'] if r['min_h'] is not None else float('nan'):8.3f}  "
                  f"{r['min_distance_m'] if r['min_distance_m'] is not None else float('nan'):10.4f}  "
                  f"{r['max_tracking_error_m'] if r['max_tracking_error_m'] is not None else float('nan'):11.3f}  "
                  f"{str(r['ring_passed']):<5} {r['returned']}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(table, fh, indent=1, default=str)


if __name__ == "__main__":
    main()
