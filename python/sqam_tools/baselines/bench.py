"""`sqam bench`: the paper's benchmark (sec. 4, Table 1, Fig. 5) on any scenario.

Every method plans the same scenario (start, target, robot), is evaluated by the same metrics
(:func:`common.evaluate`, against the true obstacle SQs) and runs once per seed.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from .. import metrics
from .common import Problem, Result, evaluate, make_problem
from .ellipse import ellipse_scenario, run_ellipse, run_proposed
from .mppi import DEFAULTS as MPPI_DEFAULTS, run_mppi
from .rrt_star import DEFAULTS as RRT_DEFAULTS, run_rrt_star

METHODS = ("proposed", "ellipse", "ellipse_circumscribed", "rrt_star", "mppi")
LABELS = {"proposed": "Proposed (SQ)", "ellipse": "Ellipse (same axes)", "ellipse_circumscribed": "Ellipse (circumscr.)",
          "rrt_star": "RRT* (OMPL)", "mppi": "MPPI (N=50)"}
METRICS = ("planning_time_s", "min_distance_m", "arc_length_m", "jerkiness")
# RRT*'s anytime times (info): first exact solution, best cost within 10 % / 1 % of the cost at the budget
RRT_TIMES = ("time_to_first_s", "time_to_within_10pct_s", "time_to_within_1pct_s")
RATIO_KEYS = {"budget": "planning_time_s", "first_solution": "time_to_first_s",
              "within_10pct": "time_to_within_10pct_s", "within_1pct": "time_to_within_1pct_s"}
# Table 1 of the paper (one scenario, its own robot and obstacles): time [s], min distance [m],
# arc length [m], jerkiness.
PAPER = {"proposed": (0.128, 0.0644, 1.375, 0.0016), "ellipse": (0.113, -0.0049, 1.383, 0.0001),
         "rrt_star": (105.8, 0.0314, 1.565, 0.0032), "mppi": (0.552, 0.0039, 1.721, 0.0057)}


def run_method(method: str, problem: Problem, seed: int, options: dict | None = None) -> Result:
    """One seeded run of one method; options: {'rrt_star': {...}, 'mppi': {...}}."""
    options = options or {}
    if method == "proposed":
        return run_proposed(problem, seed)
    if method == "ellipse":
        return run_ellipse(problem, seed, "same_axes")
    if method == "ellipse_circumscribed":
        return run_ellipse(problem, seed, "circumscribed")
    if method == "rrt_star":
        return run_rrt_star(problem, seed, **options.get("rrt_star", {}))
    if method == "mppi":
        return run_mppi(problem, seed, **options.get("mppi", {}))
    raise ValueError(f"unknown method {method!r} (known: {', '.join(METHODS)})")


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (np.floating, float)):
        return None if not math.isfinite(float(v)) else float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    return v if isinstance(v, (int, str)) or v is None else str(v)


def summarize(runs: list[dict]) -> dict:
    """Median and [min, max] of each metric; planning time over all runs, the path metrics over
    the successful runs (over all runs that produced a path when none succeeded:
    'over' says which); success count."""
    ok = [r for r in runs if r["metrics"].get("success")]
    out = {"runs": len(runs), "successes": len(ok), "over": "successful runs" if ok else "all runs"}
    for k in METRICS + RRT_TIMES:
        sel = runs if (k == "planning_time_s" or not ok) else ok
        v = np.array([x for x in (r["metrics"].get(k) if k in r["metrics"] else r["info"].get(k) for r in sel)
                      if x is not None and np.isfinite(x)], float)
        out[k] = {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())} if v.size else None
    return out


def bench_scenario(scenario, seeds: int = 3, methods=METHODS, options: dict | None = None, progress=None,
                   keep_results: bool = False) -> dict:
    """Run every method on one scenario for seeds 0..seeds-1. Returns the JSON document part
    {'scenario', 'methods': {m: {'summary', 'runs': [per seed: metrics, info, trajectory]}}}."""
    problem = make_problem(scenario)
    doc = {"scenario": problem.scenario.name, "source": problem.scenario.source, "methods": {}}
    results = {}
    total = len(methods) * seeds
    k = 0
    for m in methods:
        runs = []
        for seed in range(seeds):
            k += 1
            t0 = time.perf_counter()
            r = run_method(m, problem, seed, options)
            met = evaluate(problem, r)
            if progress:
                ok = "ok" if met.get("success") else ("failed: " + (r.error or "not reached / collision"))[:90]
                progress(f"[{problem.scenario.name} {k}/{total}] {m} seed {seed}: {r.planning_time_s:.3f} s planning, "
                         f"{time.perf_counter() - t0:.1f} s total, {ok}")
            run = {"seed": seed, "metrics": met, "info": r.info, "error": r.error}
            if r.z_sys is not None:
                run["trajectory"] = {"s": r.s, "z_sys": r.z_sys}
            runs.append(_jsonable(run))
            results.setdefault(m, []).append(r)
        doc["methods"][m] = {"summary": summarize(runs), "runs": runs}
    doc["speed_ratios"] = speed_ratios(doc)
    if keep_results:
        doc["_results"], doc["_problem"] = results, problem
    return doc


def speed_ratios(doc: dict) -> dict:
    """How many times longer than the proposed planner (median planning time over its seeds) the
    baselines take (their medians): RRT* to its budget, to its first solution and to a best
    cost within 10 % / 1 % of its cost at the budget; MPPI to the end of its loop. None where
    either side is missing."""
    ms = doc["methods"]
    prop = ms.get("proposed", {}).get("summary", {}).get("planning_time_s")
    out = {"proposed_time_s": prop and prop["median"]}
    if "rrt_star" in ms:
        s = ms["rrt_star"]["summary"]
        out["rrt_star_over_proposed"] = {
            name: (s[key]["median"] / prop["median"] if prop and s.get(key) and prop["median"] > 0 else None)
            for name, key in RATIO_KEYS.items()}
    if "mppi" in ms:
        s = ms["mppi"]["summary"]["planning_time_s"]
        out["mppi_over_proposed"] = s["median"] / prop["median"] if prop and s and prop["median"] > 0 else None
    return out


#: Min distances closer than this are a tie in the orderings [m]: where two methods' minimum is the
#: target pose's own clearance (most generated scenes), their end poses differ by the planners'
#: end tolerances, ~1e-9 m, which is no ordering.
CLEARANCE_TIE = 1e-6

#: The orderings of the paper's Table 1 checked per scene on held-out (generated) scenes: name ->
#: (the methods it needs, what it says). Each is evaluated on the per-scene medians over seeds.
ORDERINGS = {
    "proposed_largest_clearance": (("proposed",), "proposed's min distance >= that of every other method with a path (ties within CLEARANCE_TIE count)"),
    "rrt_first_100x_slower": (("proposed", "rrt_star"), "RRT*'s time to its first solution >= 100 x proposed's planning time"),
    "rrt_budget_100x_slower": (("proposed", "rrt_star"), "RRT*'s time to its budget >= 100 x proposed's planning time"),
    "mppi_slower_and_longer": (("proposed", "mppi"), "MPPI's planning time and arc length > proposed's (where an MPPI seed succeeded)"),
    "ellipse_closer": (("proposed", "ellipse"), "the same-axes ellipse's min distance < proposed's by more than CLEARANCE_TIE (it cuts corners)"),
}


def _median(doc: dict, m: str, key: str):
    v = (doc["methods"].get(m) or {}).get("summary", {}).get(key)
    return None if v is None else v["median"]


def scene_orderings(doc: dict) -> dict:
    """{ordering: True / False / None (a method missing or without a path)} of one scene's doc."""
    md = {m: _median(doc, m, "min_distance_m") for m in doc["methods"]}
    # "with a path": a method none of whose seeds succeeded (refused, collided, never reached) has
    # no path to compare; its table row shows metrics over all seeds (marked *), which are not one.
    ok = {m: (doc["methods"][m].get("summary") or {}).get("successes", 0) > 0 for m in doc["methods"]}
    t = {m: _median(doc, m, "planning_time_s") for m in doc["methods"]}
    L = {m: _median(doc, m, "arc_length_m") for m in doc["methods"]}
    ttf = _median(doc, "rrt_star", "time_to_first_s")
    out = {}
    for name, (needs, _) in ORDERINGS.items():
        if any(m not in doc["methods"] for m in needs) or md.get("proposed") is None:
            out[name] = None
        elif name == "proposed_largest_clearance":
            others = [v for m, v in md.items() if m != "proposed" and v is not None and ok[m]]
            out[name] = all(md["proposed"] >= v - CLEARANCE_TIE for v in others) if others else None
        elif name == "rrt_first_100x_slower":
            out[name] = None if ttf is None or not t["proposed"] else bool(ttf >= 100.0 * t["proposed"])
        elif name == "rrt_budget_100x_slower":
            out[name] = None if t.get("rrt_star") is None or not t["proposed"] else bool(t["rrt_star"] >= 100.0 * t["proposed"])
        elif name == "mppi_slower_and_longer":
            out[name] = None if L.get("mppi") is None or L.get("proposed") is None or not ok["mppi"] else \
                bool(t["mppi"] > t["proposed"] and L["mppi"] > L["proposed"])
        elif name == "ellipse_closer":
            out[name] = None if md.get("ellipse") is None else bool(md["ellipse"] < md["proposed"] - CLEARANCE_TIE)
    return out


def held_out_summary(docs: list[dict]) -> dict:
    """Table 1 on held-out scenes: per method the median over scenes of the per-scene medians
    (and the successes), and per ordering of the paper the share of scenes where it holds (over
    the scenes where it is defined)."""
    methods = list(dict.fromkeys(m for d in docs for m in d["methods"]))
    per_method = {}
    for m in methods:
        row = {"scenes": sum(m in d["methods"] for d in docs),
               "successes": sum(d["methods"][m]["summary"]["successes"] for d in docs if m in d["methods"]),
               "runs": sum(d["methods"][m]["summary"]["runs"] for d in docs if m in d["methods"])}
        for k in METRICS + RRT_TIMES:
            v = [x for x in (_median(d, m, k) for d in docs if m in d["methods"]) if x is not None]
            row[k] = float(np.median(v)) if v else None
        per_method[m] = row
    rows = [{"scene": d["scenario"], **scene_orderings(d)} for d in docs]
    shares = {}
    for name in ORDERINGS:
        v = [r[name] for r in rows if r[name] is not None]
        shares[name] = {"holds": int(sum(v)), "of": len(v), "share": (sum(v) / len(v)) if v else None}
    return {"scenes": len(docs), "methods": per_method, "orderings": shares, "per_scene": rows,
            "definitions": {k: v[1] for k, v in ORDERINGS.items()}}


def format_held_out(h: dict) -> str:
    lines = [f"Table 1 on {h['scenes']} held-out scenes (medians over scenes of the per-scene medians; path metrics over "
             f"each scene's successful seeds)",
             f"{'method':<22} {'ok':>9} {'time [s]':>10} {'first sol. [s]':>15} {'min dist [m]':>13} {'arc [m]':>8} {'jerkiness':>10}"]
    for m, r in h["methods"].items():
        lines.append(f"{LABELS.get(m, m):<22} {r['successes']:>4}/{r['runs']:<4} {_fmt(r['planning_time_s'], '.4f'):>10} "
                     f"{_fmt(r['time_to_first_s'], '.3f'):>15} {_fmt(r['min_distance_m'], '.4f'):>13} "
                     f"{_fmt(r['arc_length_m'], '.3f'):>8} {_fmt(r['jerkiness'], '.3g'):>10}")
    lines.append("The paper's orderings, share of scenes where each holds:")
    for name, s in h["orderings"].items():
        share = "—" if s["share"] is None else f"{100 * s['share']:.0f} %"
        lines.append(f"  {name:<28} {s['holds']:>3}/{s['of']:<3} {share:>6}  ({h['definitions'][name]})")
    return "\n".join(lines)


def _fmt(x, spec):
    return "—" if x is None else format(x, spec)


def format_table(doc: dict) -> str:
    """The Table-1 analogue of one scenario: medians [min..max] over seeds, the paper's row beside."""
    lines = [f"Benchmark on '{doc['scenario']}': medians over seeds, time [min..max] over all seeds, path metrics over the "
             f"successful seeds (* = none succeeded: over all); paper's Table 1 in parentheses (its own scenario)",
             f"{'method':<22} {'ok':>5} {'time [s]':>22} {'first sol. [s]':>15} {'to 10 % [s]':>12} {'to 1 % [s]':>11} "
             f"{'min dist [m]':>24} {'arc [m]':>16} {'jerkiness':>20}"]
    for m, e in doc["methods"].items():
        s = e["summary"]
        p = PAPER.get(m)

        def cell(key, spec, i):
            v = s.get(key)
            txt = "—" if v is None else (f"{format(v['median'], spec)}" +
                                          (f" [{format(v['min'], spec)}..{format(v['max'], spec)}]" if v["max"] > v["min"] and key == "planning_time_s" else ""))
            return txt + (f" ({p[i]:g})" if p is not None else "")

        ttf, t10, t1 = (s.get(k) for k in RRT_TIMES)
        star = "*" if s["successes"] == 0 else " "
        lines.append(f"{LABELS.get(m, m):<22} {s['successes']:>2}/{s['runs']:<1}{star} {cell('planning_time_s', '.4f', 0):>22} "
                     f"{_fmt(ttf and ttf['median'], '.3f'):>15} {_fmt(t10 and t10['median'], '.3f'):>12} "
                     f"{_fmt(t1 and t1['median'], '.3f'):>11} {cell('min_distance_m', '.4f', 1):>24} "
                     f"{cell('arc_length_m', '.3f', 2):>16} {cell('jerkiness', '.3g', 3):>20}")
    r = doc.get("speed_ratios") or speed_ratios(doc)
    rr = r.get("rrt_star_over_proposed")
    if rr:
        lines.append("RRT* time / proposed time (medians): " + ", ".join(
            f"{name.replace('_', ' ').replace('pct', ' %')} {_fmt(v, '.0f')}x" for name, v in rr.items()) +
            " (the 'within' times: best cost within 10 % / 1 % of RRT*'s cost at the budget)")
    if r.get("mppi_over_proposed") is not None:
        lines.append(f"MPPI time / proposed time (medians): {r['mppi_over_proposed']:.0f}x")
    return "\n".join(lines)


def plot(docs: list[dict], out: str, seed: int = 0):
    """Fig. 5 analogue: one row per scenario, one panel per method: the true obstacle SQs (grey),
    the ellipses a variant planned around (dashed), the end-effector path of the given seed,
    the robot at the start and at the end, the target."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..scenario import load_scenario

    methods = list(docs[0]["methods"])
    fig, axes = plt.subplots(len(docs), len(methods), figsize=(3.3 * len(methods), 3.4 * len(docs)), squeeze=False)
    for row, doc in enumerate(docs):
        problem = doc.get("_problem") or make_problem(doc["source"] if doc["source"] != "<dict>" else doc["scenario"])
        sc = problem.scenario
        for col, m in enumerate(methods):
            ax = axes[row, col]
            for sh, T in zip(problem.obstacle_shapes, problem.obstacle_poses):
                b = metrics.boundary(sh, 128) @ T[:2, :2].T + T[:2, 2]
                ax.fill(b[:, 0], b[:, 1], color="0.6", lw=0)
            if m.startswith("ellipse"):
                esc = ellipse_scenario(sc, "same_axes" if m == "ellipse" else "circumscribed")
                for sh, T in zip(esc.obstacle_shapes2(), esc.obstacle_poses2()):
                    b = metrics.boundary(sh, 128) @ T[:2, :2].T + T[:2, 2]
                    ax.plot(*np.vstack([b, b[:1]]).T, "k--", lw=0.7)
            runs = doc["methods"][m]["runs"]
            run = next((r for r in runs if r["seed"] == seed), runs[0])
            ax.plot(*problem.target[:2], "r*", ms=10)
            title = LABELS.get(m, m)
            if "trajectory" in run:
                Z = np.asarray(run["trajectory"]["z_sys"], float)
                E = problem.geom.eef_many(Z)
                for z, c in ((Z[0], "tab:green"), (Z[-1], "tab:blue")):
                    for sh, T in zip(problem.body_shapes, problem.geom.sq_poses_many(z[None])[0]):
                        b = metrics.boundary(sh, 64) @ T[:2, :2].T + T[:2, 2]
                        ax.plot(*np.vstack([b, b[:1]]).T, color=c, lw=0.6)
                ax.plot(E[:, 0], E[:, 1], "m-", lw=1.2)
                mt = run["metrics"]
                title += f"\nd_min {mt['min_distance_m']:.3f} m, L {mt['arc_length_m']:.2f} m" + ("" if mt["success"] else " (fail)")
            else:
                title += "\n(no path: " + (run.get("error") or "")[:28] + ")"
            ax.set_title(title, fontsize=8)
            ws = sc.workspace
            ax.set_xlim(ws[0], ws[1]); ax.set_ylim(ws[2], ws[3])
            ax.set_aspect("equal")
            ax.tick_params(labelsize=6)
            if col == 0:
                ax.set_ylabel(doc["scenario"])
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)


def default_progress(msg: str):
    print(msg, file=sys.stderr, flush=True)
