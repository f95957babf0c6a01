"""The perturbation ranges of a campaign (``config/sweeps/<scenario>.yaml``): their schema,
validation (:func:`load_ranges`) and the draws of one run (:func:`perturb`)."""
from __future__ import annotations

import copy
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..config import read_source
from ..scenario import config_dir

# (section, key): ("half", upper bound) -> a number w >= 0, draws U(-w, w) around the nominal;
#                 ("interval", (lo, hi)) -> [a, b] with lo <= a <= b <= hi, draws U(a, b);
#                 ("number", (lo, hi)) -> a plain setting.
RANGE_SCHEMA: dict[tuple[str, str], tuple[str, Any]] = {
    ("obstacles", "position_xy"): ("half", 1.0),
    ("obstacles", "yaw"): ("half", math.pi),
    ("obstacles", "size_rel"): ("half", 0.5),
    ("start", "position_xy"): ("half", 1.0),
    ("start", "yaw"): ("half", math.pi),
    ("target", "position_xy"): ("half", 1.0),
    ("target", "heading"): ("half", math.pi),
    ("model", "mass_error"): ("interval", (-0.5, 0.5)),
    ("model", "inertia_error"): ("interval", (-0.5, 0.5)),
    ("wind", "force"): ("interval", (0.0, 20.0)),
    ("gust", "peak"): ("interval", (0.0, 20.0)),
    ("gust", "start"): ("interval", (0.0, 1e4)),
    ("gust", "duration"): ("interval", (1e-3, 1e4)),
    ("noise", "position_std"): ("interval", (0.0, 1.0)),
    ("noise", "attitude_std"): ("interval", (0.0, 1.0)),
    ("latency", "measurement_delay"): ("interval", (0.0, 0.25)),  # the plant buffers 255 periods (1 kHz)
    ("run", "settle"): ("number", (0.0, 1e4)),
}
#: Keys that earlier versions read and this one does not: named in the error, with what replaced them.
REMOVED_KEYS = {("run", "success_tolerance"): "a run's success is the mission's own task_completed (ring passed, "
                                              "returned, safe), not a final position tolerance"}


def default_ranges_path(scenario_name: str) -> Path | None:
    p = config_dir() / "sweeps" / f"{scenario_name}.yaml"
    return p if p.is_file() else None


def load_ranges(source: str | os.PathLike | dict) -> dict:
    """Validated perturbation ranges (nested dict). Errors are ValueError naming the key and value."""
    raw, label = read_source(source, "<ranges>")
    if not isinstance(raw, dict):
        raise ValueError(f"{label}: top level = {raw!r} must be a mapping of sections")
    sections = sorted({s for s, _ in RANGE_SCHEMA})
    out: dict[str, dict] = {s: {} for s in sections}
    for sec, body in raw.items():
        if sec not in sections:
            raise ValueError(f"{label}: {sec} is not a known section (known: {', '.join(sections)})")
        if not isinstance(body, dict):
            raise ValueError(f"{label}: {sec} = {body!r} must be a mapping")
        for k in body:
            if (sec, k) in REMOVED_KEYS:
                raise ValueError(f"{label}: {sec}.{k} is no longer used ({REMOVED_KEYS[(sec, k)]}): remove it")
            if (sec, k) not in RANGE_SCHEMA:
                known = ", ".join(k2 for s2, k2 in RANGE_SCHEMA if s2 == sec)
                raise ValueError(f"{label}: {sec}.{k} is not a known key (known: {known})")
    for (sec, key), (kind, bound) in RANGE_SCHEMA.items():
        path = f"{sec}.{key}"
        if key not in (raw.get(sec) or {}):
            raise ValueError(f"{label}: {path} is missing")
        v = raw[sec][key]

        def num(x, where):
            try:  # float() of an int beyond the double range raises OverflowError
                ok = not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(float(x))
            except OverflowError:
                ok = False
            if not ok:
                raise ValueError(f"{label}: {where} = {x!r} must be a finite number")
            return float(x)

        if kind == "half":
            w = num(v, path)
            if not 0.0 <= w <= bound:
                raise ValueError(f"{label}: {path} = {v!r} must be in [0, {bound:g}]")
            out[sec][key] = w
        elif kind == "interval":
            if not isinstance(v, (list, tuple)) or len(v) != 2:
                raise ValueError(f"{label}: {path} = {v!r} must be a list [low, high]")
            a, b = num(v[0], f"{path}[0]"), num(v[1], f"{path}[1]")
            lo, hi = bound
            if not lo <= a <= b <= hi:
                raise ValueError(f"{label}: {path} = {v!r} must satisfy {lo:g} <= low <= high <= {hi:g}")
            out[sec][key] = [a, b]
        else:
            x = num(v, path)
            lo, hi = bound
            if not lo <= x <= hi:
                raise ValueError(f"{label}: {path} = {v!r} must be in [{lo:g}, {hi:g}]")
            out[sec][key] = x
    return out


def perturb(raw: dict, ranges: dict, rng: np.random.Generator) -> tuple[dict, dict]:
    """A perturbed copy of the scenario dict and the drawn parameters.

    The draws happen in a fixed order and every range is drawn even when its width is zero, so
    a run's stream never depends on the other ranges' values."""
    sc = copy.deepcopy(raw)
    r = ranges
    p: dict[str, float] = {}
    U = rng.uniform
    w_xy, w_yaw, w_size = r["obstacles"]["position_xy"], r["obstacles"]["yaw"], r["obstacles"]["size_rel"]
    shift = 0.0
    for o in sc["obstacles"]:
        dx, dy, dyaw = U(-w_xy, w_xy), U(-w_xy, w_xy), U(-w_yaw, w_yaw)
        scale = [1.0 + U(-w_size, w_size) for _ in range(3)]
        o["position"] = [float(o["position"][0]) + dx, float(o["position"][1]) + dy, float(o["position"][2])]
        o["yaw"] = float(o.get("yaw", 0.0)) + dyaw
        o["a"] = [float(a) * s for a, s in zip(o["a"], scale)]
        shift = max(shift, math.hypot(dx, dy))
    p["obstacle_max_shift_m"] = shift
    w = r["start"]["position_xy"]
    ds = [U(-w, w), U(-w, w), U(-r["start"]["yaw"], r["start"]["yaw"])]
    start = [float(v) for v in sc["start"]]
    sc["start"] = [start[0] + ds[0], start[1] + ds[1], start[2] + ds[2], *start[3:]]
    p.update(start_dx_m=ds[0], start_dy_m=ds[1], start_dpsi_rad=ds[2])
    w = r["target"]["position_xy"]
    dt = [U(-w, w), U(-w, w), U(-r["target"]["heading"], r["target"]["heading"])]
    tgt = [float(v) for v in sc["target"]]
    sc["target"] = [tgt[0] + dt[0], tgt[1] + dt[1], tgt[2] + dt[2]]
    if sc.get("ring") is not None:
        c = [float(v) for v in sc["ring"]["center"]]
        sc["ring"] = dict(sc["ring"], center=[c[0] + dt[0], c[1] + dt[1], c[2]])
    p.update(target_dx_m=dt[0], target_dy_m=dt[1], target_dheading_rad=dt[2])
    p["mass_error"] = U(*r["model"]["mass_error"])
    p["inertia_error"] = U(*r["model"]["inertia_error"])
    wind, wind_dir = U(*r["wind"]["force"]), U(0.0, 2 * math.pi)
    gust, gust_dir = U(*r["gust"]["peak"]), U(0.0, 2 * math.pi)
    gust_start, gust_dur = U(*r["gust"]["start"]), U(*r["gust"]["duration"])
    p.update(wind_N=wind, wind_dir_rad=wind_dir, gust_peak_N=gust, gust_dir_rad=gust_dir,
             gust_start_s=gust_start, gust_duration_s=gust_dur)
    p["noise_position_std"] = U(*r["noise"]["position_std"])
    p["noise_attitude_std"] = U(*r["noise"]["attitude_std"])
    p["measurement_delay_s"] = U(*r["latency"]["measurement_delay"])
    p["noise_seed"] = int(rng.integers(1, 2**62))
    sim: dict[str, Any] = {
        "mass_error": p["mass_error"], "inertia_error": p["inertia_error"],
        "wind": [wind * math.cos(wind_dir), wind * math.sin(wind_dir), 0.0],
        "noise": {"position_std": p["noise_position_std"], "attitude_std": p["noise_attitude_std"]},
    }
    if gust > 0:
        sim["gust"] = {"start": gust_start, "duration": gust_dur,
                       "peak": [gust * math.cos(gust_dir), gust * math.sin(gust_dir), 0.0]}
    if p["measurement_delay_s"] > 0:
        sim["measurement_delay"] = p["measurement_delay_s"]
    sc["simulation"] = sim
    return sc, p
