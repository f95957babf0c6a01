"""The safety figures of a sweep from its rows: :func:`summarize` (shares, worst runs with their
replay commands, per scene family, per disturbance bin), the histograms (:func:`plot`) and the
one-screen text (:func:`format_summary`)."""
from __future__ import annotations

import numpy as np

#: The histogram panels (column, axis label) of :func:`plot` and of the HTML summary (replay_sweep).
PANELS = (("min_h", "min h_co over the flight [-]"), ("margin_low_N", "min T - T_min [N]"),
          ("margin_high_N", "T_max - max T [N]"), ("min_distance_m", "independent min distance [m]"),
          ("final_position_error_m", "final base position error [m]"), ("step_p99_ns", "controller step p99 [us]"))


def summarize(rows: list[dict], replay: str = "sqam sweep ... --only {index}", expected_runs: int | None = None) -> dict:
    n = len(rows)
    flown = [r for r in rows if r["outcome"] == "flown"]
    outcomes: dict[str, int] = {}
    for r in rows:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    statuses: dict[str, int] = {}
    for r in flown:
        for s in (r["statuses"] or "").split("|"):
            if s:
                statuses[s] = statuses.get(s, 0) + 1
    plan_status: dict[str, int] = {}
    for r in flown:
        plan_status[r["plan_status"] or ""] = plan_status.get(r["plan_status"] or "", 0) + 1
    safe_both = [r for r in flown if r["h_nonneg"] and r["thrust_ok"]]

    def worst(col, fn=min):
        cand = [r for r in flown if r[col] is not None]
        if not cand:
            return None
        r = fn(cand, key=lambda x: x[col])
        return {"value": r[col], "run": r["run"], "seed0": r["seed0"], "noise_seed": r["noise_seed"],
                "replay": replay.format(index=r["run"])}

    def share(k, d):
        return k / d if d else None

    failed_plan = [r for r in rows if r["outcome"] != "flown"]
    margin = {r["run"]: limit_margin_fraction(r) for r in flown}
    doc = {
        "runs": n,
        "runs_requested": expected_runs,
        "outcomes": outcomes,
        "success_rate": share(sum(bool(r["success"]) for r in rows), n),
        "success_definition": "flown, plan reached and the mission's task_completed (safe: min h > 0, independent "
                              "min distance > 0, thrusts within limits; ring passed; returned to the start)",
        "share_h_nonneg_and_thrust_ok_of_flown": share(len(safe_both), len(flown)),
        "share_h_nonneg_and_thrust_ok_of_all": share(len(safe_both), n),
        "share_h_nonneg_of_flown": share(sum(bool(r["h_nonneg"]) for r in flown), len(flown)),
        "share_thrust_ok_of_flown": share(sum(bool(r["thrust_ok"]) for r in flown), len(flown)),
        "share_min_distance_positive_of_flown": share(sum(r["min_distance_m"] > 0 for r in flown), len(flown)),
        "worst": {
            "min_h": worst("min_h"),
            "margin_low_N": worst("margin_low_N"),
            "margin_high_N": worst("margin_high_N"),
            "min_distance_m": worst("min_distance_m"),
            "final_position_error_m": worst("final_position_error_m", max),
            "max_tracking_error_m": worst("max_tracking_error_m", max),
            "step_p99_ns": worst("step_p99_ns", max),
            "step_max_ns": worst("step_max_ns", max),
        },
        "limit_touched_runs": sum(m is not None and m <= TOUCH_FRACTION for m in margin.values()),
        "limit_within_10pct_runs": sum(m is not None and m < 0.1 for m in margin.values()),
        "by_scene_family": by_family(flown, rows, margin),
        "stopped_runs": sum(bool(r.get("stopped")) for r in flown),
        "stopped_held_safely_runs": sum(bool(r.get("stopped")) and bool(r.get("held_safely")) for r in flown),
        "hold_reasons": {k: sum(r.get("hold_reason") == k for r in flown)
                         for k in sorted({r.get("hold_reason") for r in flown if r.get("hold_reason")})},
        "preflight_exceeded_runs": sum(r.get("preflight_ok") is False for r in flown),
        "controller_step_ns_median_of_p50": float(np.median([r["step_p50_ns"] for r in flown])) if flown else None,
        "controller_step_ns_median_of_p99": float(np.median([r["step_p99_ns"] for r in flown])) if flown else None,
        "statuses_seen_runs": statuses,
        "plan_status_runs": plan_status,
        "not_flown": [{"run": r["run"], "outcome": r["outcome"], "message": r["message"],
                       "replay": replay.format(index=r["run"])} for r in failed_plan[:20]],
        "safe_share_by": {c: breakdown(flown, c) for c in BREAKDOWN_COLUMNS},
        "wall_s_median": float(np.median([r["wall_s"] for r in rows])) if rows else None,
        "replay": replay,
    }
    return doc


#: A run "touches" a thrust limit when its extreme thrust comes within this fraction of the range
#: T_max - T_min of T_min or T_max (0.1 % = 0.014 N on the bundled vehicle).
TOUCH_FRACTION = 1e-3


def limit_margin_fraction(r: dict) -> float | None:
    """The run's smaller thrust margin to either limit, as a fraction of the range T_max - T_min
    (None for a row without thrust figures)."""
    if any(r.get(k) is None for k in ("thrust_min_N", "thrust_max_N", "margin_low_N", "margin_high_N")):
        return None
    span = (r["thrust_max_N"] + r["margin_high_N"]) - (r["thrust_min_N"] - r["margin_low_N"])
    return min(r["margin_low_N"], r["margin_high_N"]) / span


def scene_family(r: dict) -> str:
    """The family of a row's scene: its name without the trailing ``_SEED`` of a generated scene."""
    name = r.get("scene") or ""
    head, _, tail = name.rpartition("_")
    return head if head and tail.isdigit() else name


def by_family(flown: list[dict], rows: list[dict], margin: dict[int, float | None]) -> dict:
    """Per scene family: runs, flown, h >= 0 and thrusts ok, limit touched, worst tracking error.
    margin: run -> limit_margin_fraction of the flown rows."""
    out: dict[str, dict] = {}
    for r in rows:
        d = out.setdefault(scene_family(r), {"runs": 0, "flown": 0, "h_nonneg_and_thrust_ok": 0, "limit_touched": 0,
                                             "max_tracking_error_m": None})
        d["runs"] += 1
    for r in flown:
        d = out[scene_family(r)]
        d["flown"] += 1
        d["h_nonneg_and_thrust_ok"] += bool(r["h_nonneg"] and r["thrust_ok"])
        m = margin[r["run"]]
        d["limit_touched"] += m is not None and m <= TOUCH_FRACTION
        if r["max_tracking_error_m"] is not None:
            d["max_tracking_error_m"] = max(d["max_tracking_error_m"] or 0.0, r["max_tracking_error_m"])
    return out


BREAKDOWN_COLUMNS = ("gust_peak_N", "wind_N", "mass_error", "inertia_error", "obstacle_max_shift_m",
                     "noise_position_std")


def breakdown(rows: list[dict], col: str, bins: int = 4) -> list[dict]:
    """Share of runs with h >= 0 throughout and thrusts within limits, per quantile bin of a
    drawn parameter: which disturbance drives the unsafe runs."""
    x = np.array([r[col] for r in rows if r[col] is not None], float)
    if x.size == 0:
        return []
    edges = np.unique(np.quantile(x, np.linspace(0, 1, bins + 1)))
    out = []
    for k in range(len(edges) - 1):
        lo, hi = edges[k], edges[k + 1]
        sel = [r for r in rows if r[col] is not None and (lo <= r[col] < hi or (k == len(edges) - 2 and r[col] == hi))]
        ok = sum(bool(r["h_nonneg"] and r["thrust_ok"]) for r in sel)
        out.append({"range": [float(lo), float(hi)], "runs": len(sel), "share_safe": ok / len(sel) if sel else None})
    return out


def plot(rows: list[dict], path, title: str = "sqam sweep") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    flown = [r for r in rows if r["outcome"] == "flown"]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for ax, (col, label) in zip(axes.ravel(), PANELS):
        x = np.array([r[col] for r in flown if r[col] is not None], float)
        if col == "step_p99_ns":
            x = x / 1e3
        if x.size:
            ax.hist(x, bins=40, color="tab:blue")
        if col in ("min_h", "margin_low_N", "margin_high_N", "min_distance_m"):
            ax.axvline(0.0, color="r", ls="--", lw=1)
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
    fig.suptitle(f"{title} ({len(flown)} flown)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def format_summary(doc: dict) -> str:
    def pct(x):
        return "n/a" if x is None else f"{100 * x:.1f} %"

    lines = [f"runs {doc['runs']} (outcomes {doc['outcomes']}), success rate {pct(doc['success_rate'])}",
             f"h >= 0 throughout and thrusts within limits: {pct(doc['share_h_nonneg_and_thrust_ok_of_flown'])} of "
             f"flown runs, {pct(doc['share_h_nonneg_and_thrust_ok_of_all'])} of all runs"]
    for k, w in doc["worst"].items():
        if w is not None:
            lines.append(f"  worst {k:<24} {w['value']:.6g}  (run {w['run']}, seed0 {w['seed0']}): {w['replay']}")
    for c, bins in doc.get("safe_share_by", {}).items():
        if bins:
            lines.append(f"  h >= 0 and thrusts ok by {c}: " + ", ".join(
                f"[{b['range'][0]:.3g}, {b['range'][1]:.3g}] {pct(b['share_safe'])} of {b['runs']}" for b in bins))
    if "limit_touched_runs" in doc:
        lines.append(f"  thrust limit touched (within {100 * TOUCH_FRACTION:g} % of the range): "
                     f"{doc['limit_touched_runs']} flown runs; within 10 %: {doc['limit_within_10pct_runs']}")
    fam = doc.get("by_scene_family") or {}
    if len(fam) > 1:
        for k, d in sorted(fam.items()):
            trk = "n/a" if d["max_tracking_error_m"] is None else f"{d['max_tracking_error_m']:.3f} m"
            lines.append(f"  {k:<12} {d['flown']}/{d['runs']} flown, {d['h_nonneg_and_thrust_ok']} h >= 0 and thrusts "
                         f"ok, {d['limit_touched']} touched a limit, worst tracking {trk}")
    if doc.get("stopped_runs"):
        lines.append(f"  stopped and held: {doc['stopped_runs']} runs ({doc['stopped_held_safely_runs']} safely), "
                     f"reasons {doc['hold_reasons']}")
    if doc.get("preflight_exceeded_runs"):
        lines.append(f"  pre-flight: the disturbance envelope exceeded the lateral authority in "
                     f"{doc['preflight_exceeded_runs']} runs")
    lines.append(f"  statuses seen (runs): {doc['statuses_seen_runs']}   plan status (runs): {doc['plan_status_runs']}")
    return "\n".join(lines)
