"""The HOCBF / DOB ablations: the same mission (same seed, gust, wind, mismatch and noise) with
the barrier rows or the disturbance observer off, beside the full controller."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .flight import MissionResult, plant_scenario, run
from .options import MissionOptions
from .plots import phase_bands


#: Ablation name -> run() keyword arguments. 'hocbf': no HOCBF rows in the QP (eq. 21 dropped;
#: the proxies are still evaluated, so h_min is still logged); 'dob': no disturbance observer
#: (eq. 15's d^ stays 0: the outer loop alone against wind, gust and model mismatch).
ABLATIONS = {"none": {}, "hocbf": {"safety": {"barrier_enabled": False}}, "dob": {"use_dob": False}}

ABLATION_FIELDS = ("min_h", "min_distance_m", "max_tracking_error_m", "rms_tracking_error_m", "thrust_min_N",
                   "thrust_max_N", "ring_passed", "returned", "return_error_m", "control_lost_at_s", "safe",
                   "statuses_seen", "min_distance_where")


def ablate(scenario, which=("hocbf", "dob"), base: MissionResult | None = None, settle: float = 5.0,
           seed: int = 1, progress=None, mission: dict | MissionOptions | None = None,
           disturbance: dict | None = None, check_every: int = 20, timing: str | None = None) -> dict:
    """The same mission (same seed: the same gust, wind, mismatch and noise) with the HOCBF rows
    off and / or the DOB off, beside the full controller. base: a finished full run to reuse
    (its disturbance overrides and timing are reused too). timing: as in :func:`run`.
    Returns {'table': {variant: ABLATION_FIELDS}, 'results': {variant: MissionResult}}."""
    say = progress or (lambda msg: None)
    for w in which:
        if w not in ABLATIONS or w == "none":
            raise ValueError(f"ablate: unknown ablation {w!r} (expected hocbf, dob)")
    results = {}
    if base is None:
        say("ablation: full controller ...")
        base = run(scenario, settle=settle, seed=seed, progress=progress, mission=mission, disturbance=disturbance,
                   check_every=check_every, timing=timing)
    else:
        disturbance = base.summary.disturbance_overrides or None
        seed = base.summary.seed
        timing = base.summary.timing
    results["full"] = base
    for w in which:
        say(f"ablation: {w} off ...")
        results[f"{w}_off"] = run(base.scenario, settle=settle, seed=seed, progress=progress,
                                  mission=mission if mission is not None else base.options, disturbance=disturbance,
                                  check_every=check_every, timing=timing, **ABLATIONS[w])
    table = {k: {f: r.summary[f] for f in ABLATION_FIELDS} for k, r in results.items()}
    return {"table": table, "results": results}


def save_ablation(ab: dict, out_dir) -> dict:
    """ablation.json (the table) and ablation.png (clearance, tracking error, thrust envelope)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = ab["results"]
    base = res["full"]
    doc = {"scenario": base.scenario.name, "seed": base.summary.seed,
           "disturbances": {**plant_scenario(base.scenario, base.summary.seed), **base.summary.disturbance_overrides},
           "variants": {"full": "HOCBF rows + DOB (the proposed controller)",
                        "hocbf_off": "SafetySettings.barrier_enabled = false: no HOCBF rows",
                        "dob_off": "Controller.dob_enabled = false: no disturbance observer"},
           "table": ab["table"]}
    (out / "ablation.json").write_text(json.dumps(doc, indent=2))
    fig, ax = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    styles = {"full": "k", "hocbf_off": "tab:red", "dob_off": "tab:blue"}
    for name, r in res.items():
        log = r.log
        t = np.asarray(log["t"])
        c = styles.get(name, None)
        ax[0].plot(log["clearance_t"], np.minimum(log["clearance_m"], 0.5), color=c, lw=1, label=name)
        ax[1].semilogy(t, np.maximum(np.asarray(log["h_min"]), 1e-4), color=c, lw=0.8)
        err = np.linalg.norm(np.asarray(log["q"])[:, :3] - np.asarray(log["q_t"])[:, :3], axis=1)
        ax[2].semilogy(t, np.maximum(err, 1e-4), color=c, lw=0.8)
        T = np.asarray(log["T"])
        ax[3].fill_between(t[::10], T[::10].min(axis=1), T[::10].max(axis=1), color=c, alpha=0.25, lw=0)
    ax[0].axhline(0.0, color="r", lw=0.8)
    ax[0].set_ylabel("min distance [m]\n(independent check)")
    ax[1].set_ylabel("min h_co (log)")
    ax[2].set_ylabel("|p - p_t| [m] (log)")
    for v in base.summary.thrust_limits_N:
        ax[3].axhline(v, color="r", ls="--", lw=0.8)
    ax[3].set_ylabel("thrust range [N]")
    ax[3].set_xlabel("t [s]")
    dist = doc["disturbances"]
    for a in ax:
        phase_bands(a, base.phases)
        if dist.get("gust_peak", 0.0) > 0.0:
            g0, g1 = dist["gust_start"], dist["gust_start"] + dist["gust_duration"]
            a.axvspan(g0, g1, color="tab:cyan", alpha=0.15, lw=0)
    ax[0].legend(fontsize=8, loc="upper right")
    fig.suptitle(f"{base.scenario.name}: ablations under the same gust (cyan band)")
    fig.tight_layout()
    fig.savefig(out / "ablation.png", dpi=100)
    plt.close(fig)
    return {"ablation_json": str(out / "ablation.json"), "ablation_png": str(out / "ablation.png")}
