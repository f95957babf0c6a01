"""Closed-loop flights with the cold-solve budget (safety.proxy_cold_budget) against the unbudgeted
controller: the lab mission and seeded generated scenes (sqam_tools.scenes), each flown by
``sqam_tools.mission.run`` with the same seed, once per budget. Prints per flight the max tracking
error, the flight's thrust margin, min h, the independent min distance and completion, and per
budget the worst change against the unbudgeted run. A measurement, not a test
(docs/firmware.md "Work bound").

    python benchmarks/cold_budget_flights.py --scenes 8 --seed0 800 --timing feasible --budgets 1,2,4
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from sqam_tools import control, mission, scenes
from sqam_tools.model import AerialManipulator

OFF = 240  # kMaxPairs: no budget
FIELDS = ("max_tracking_error_m", "flight_thrust_margin_N", "min_h", "min_distance_m", "task_completed",
          "control_lost_at_s")


def waiting(res, budget, steps=1000):
    """Replays the flight's first `steps` logged states (open loop) through a controller with the
    flight's obstacles and the budget: (live pairs, waiting pairs) at the first step, the steps with
    a waiting pair, the most waiting at once after the first step."""
    am = AerialManipulator(res.scenario.robot)
    obstacles = mission.barrier_obstacles(res.scenario, float(am.config["barrier"]["obstacle_max_aspect"]))
    ctrl = control.Controller(am, obstacles, safety={"proxy_cold_budget": budget})
    L = res.log
    ctrl.reset(L["q"][0], L["q_dot"][0], L["theta"][0], L["theta_dot"][0])
    first, n_wait, most = None, 0, 0
    for k in range(min(steps, L["q"].shape[0])):
        i = ctrl.step(L["q"][k], L["q_dot"][k], L["theta"][k], L["theta_dot"][k], L["q_t"][k], L["theta_t"][k])["info"]
        if first is None:
            first = (i["pairs_evaluated"] + i["pairs_waiting"], i["pairs_waiting"])
        else:
            most = max(most, i["pairs_waiting"])
        n_wait += i["pairs_waiting"] > 0
    return first, n_wait, most


def fly(sc, timing, budget):
    try:
        res = mission.run(sc, timing=timing, safety={"proxy_cold_budget": budget})
    except mission.PreflightRefused as exc:
        return {"refused": str(exc)}
    out = {k: res.summary[k] for k in FIELDS}
    if budget != OFF:
        (live, wait0), n_wait, most = waiting(res, budget)
        out.update(live_first=live, waiting_first=wait0, steps_waiting=n_wait, most_waiting_later=most)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--seed0", type=int, default=800)
    ap.add_argument("--timing", default="feasible")
    ap.add_argument("--budgets", default="2")
    ap.add_argument("--no-lab", action="store_true")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    budgets = [int(b) for b in args.budgets.split(",")]
    flights = [] if args.no_lab else [("lab", "lab")]
    for i in range(args.scenes):
        kind = scenes.KINDS[i % len(scenes.KINDS)]
        sc = scenes.generate(kind, args.seed0 + i // len(scenes.KINDS))
        flights.append((sc.name, sc))
    rows = []
    print(f"{'scene':<18} {'budget':>6} {'max err [m]':>11} {'margin [N]':>10} {'min h':>8} {'min dist [m]':>12}  done")
    for name, sc in flights:
        for b in [OFF] + budgets:
            r = {"scene": name, "budget": b, **fly(sc, args.timing, b)}
            rows.append(r)
            if "refused" in r:
                print(f"{name:<18} {b:>6} refused", flush=True)
                continue
            extra = (f"  first step {r['live_first']} live / {r['waiting_first']} waiting, {r['steps_waiting']} steps "
                     f"with waiting pairs in the first 1000, later at most {r['most_waiting_later']}"
                     if b != OFF else "")
            print(f"{name:<18} {b:>6} {r['max_tracking_error_m']:11.4f} {r['flight_thrust_margin_N']:10.3f} "
                  f"{r['min_h']:8.3f} {r['min_distance_m']:12.4f}  {r['task_completed']}{extra}", flush=True)
    print()
    for b in budgets:
        worse = []
        d_err = d_mar = d_h = d_dist = 0.0
        for name, _ in flights:
            off = next(x for x in rows if x["scene"] == name and x["budget"] == OFF)
            on = next(x for x in rows if x["scene"] == name and x["budget"] == b)
            if "refused" in off or "refused" in on:
                continue
            de = on["max_tracking_error_m"] - off["max_tracking_error_m"]
            dm = on["flight_thrust_margin_N"] - off["flight_thrust_margin_N"]
            dh = on["min_h"] - off["min_h"]
            dd = on["min_distance_m"] - off["min_distance_m"]
            d_err, d_mar, d_h, d_dist = max(d_err, de), min(d_mar, dm), min(d_h, dh), min(d_dist, dd)
            if de > 1e-4 or dm < -1e-3 or dh < -1e-3 or dd < -1e-4 or (off["task_completed"] and not on["task_completed"]):
                worse.append(name)
        print(f"budget {b}: worst change against off: tracking error {d_err:+.2e} m, thrust margin {d_mar:+.2e} N, "
              f"min h {d_h:+.2e}, min distance {d_dist:+.2e} m; worse flights: {', '.join(worse) or 'none'}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(rows, indent=1, default=str))


if __name__ == "__main__":
    main()
