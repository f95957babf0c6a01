"""``sqam fidelity``: what each deviation of the default from the paper does (docs/fidelity.md).

For every scene (the bundled ones and a generated family, :mod:`sqam_tools.scenes`) the mission
(:func:`sqam_tools.mission.run`) is flown with the paper variant, the default, and the default
with one deviation reverted (:data:`sqam_tools.variant.DEVIATIONS`), and each flight reports the
figures of :data:`FIGURES`. The results go to a JSON file (one record per flight, written as
they finish, so an interrupted run resumes) and the Markdown page is rendered from it.

The flights are deterministic (seeded plant, noise and scenes); the planning time is wall clock
and is the one figure two runs do not share (:data:`WALL_CLOCK`).
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from . import variant as variants

#: The bundled scenes (config/scenarios). window, hurdle and beam are planned in 3D (planner: 3d,
#: issue 19), which the paper's planar method of sec. 3 does not do: there the paper variant plans
#: with the planar planner (the literal reading) and a reverted planner-side deviation does not
#: apply (the 3D planner has no paper counterpart; recorded as not applicable, not flown).
BUNDLED = ("corners", "lab", "pillars", "shelf", "table", "tree", "window", "hurdle", "beam")
#: Generated scenes flown by default (one of each family of sqam_tools.scenes.KINDS; more with
#: --generated N: 22 flights a scene, ~10 s each on an idle core).
GENERATED_COUNT = 4
#: The generated family's first seed (scene i: family i % 4, seed SEED + i // 4, as `sqam sweep
#: generated`); no setting of sqam was tuned on these seeds (route selection: 3000-3029, its
#: held-out check 5000-5024; the tests use seeds below 3000).
GENERATED_SEED = 9100
#: Per flight: (key, header, unit/format).
FIGURES = (("success", "success", ""), ("safe", "safe", ""), ("min_distance_m", "min distance [m]", ".4f"),
           ("min_h", "h_min", ".3f"), ("max_tracking_error_m", "max tracking error [m]", ".3f"),
           ("planning_time_s", "planning [ms]", "ms"), ("plan_min_distance_m", "plan min distance [m]", ".4f"),
           ("plan_reached", "plan reached", ""), ("fallback_steps", "fallback steps", "d"))
WALL_CLOCK = ("planning_time_s",)


def configurations(keys=None) -> list[tuple[str, str, tuple]]:
    """(name, variant, reverted keys): 'paper', 'default', then 'revert:<key>' for each deviation."""
    keys = variants.KEYS if keys is None else tuple(keys)
    for k in keys:
        variants.deviation(k)
    return [("paper", "paper", ()), ("default", "default", ())] + [(f"revert:{k}", "default", (k,)) for k in keys]


def scenes(generated: int = GENERATED_COUNT, seed: int = GENERATED_SEED,
           bundled=BUNDLED) -> list[tuple[str, object]]:
    """(label, scenario name or dict) of the bundled scenes and `generated` scenes of the family."""
    from .scenes import KINDS
    from .sweep import generated_scene

    out = [(n, n) for n in bundled]
    for i in range(generated):
        raw = generated_scene(KINDS, seed, i)
        out.append((str(raw.get("name", f"generated_{i}")), raw))
    return out


def fly(scene, variant: str, revert=(), settle: float = 5.0, seed: int = 1) -> dict:
    """One flight's figures (FIGURES), or the error that stopped it (``error``)."""
    from . import mission
    from .scenario import load_scenario

    from .planner.plan import uses_3d

    t0 = time.perf_counter()
    rec = {k: None for k, _, _ in FIGURES}
    try:
        sc = load_scenario(scene)
        planner = None
        if uses_3d(sc) and variants.plan_options(variant, revert):
            if variant != "paper":
                return {**rec, "success": None, "safe": None, "applicable": False, "error": None,
                        "wall_s": time.perf_counter() - t0}
            planner = "2d"  # the paper's method is the planar planner of sec. 3
        res = mission.run(sc, settle=settle, seed=seed, variant=variant, revert=revert, planner=planner)
    except Exception as exc:  # noqa: BLE001 -- recorded: a variant that cannot plan or fly is a result
        rec.update(success=False, safe=False, error=f"{type(exc).__name__}: {' '.join(str(exc).split())}")
    else:
        s = res.summary
        rec.update(success=bool(s.task_completed), safe=bool(s.safe), min_distance_m=_num(s.min_distance_m),
                   min_h=_num(s.min_h), max_tracking_error_m=_num(s.max_tracking_error_m),
                   planning_time_s=_num(s.planning_time_s), plan_min_distance_m=_num(s.plan_min_distance_m),
                   plan_reached=bool(s.plan_reached), fallback_steps=int(s.fallback_steps), error=None,
                   statuses=list(s.statuses_seen), stopped=bool(s.stopped))
    rec["wall_s"] = time.perf_counter() - t0
    return rec


def _num(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def run(out_json, generated: int = GENERATED_COUNT, seed: int = GENERATED_SEED, bundled=BUNDLED, keys=None, progress=None,
        scene_list=None, workers: int = 1) -> dict:
    """Fly every (scene, configuration) not yet in `out_json` and return the whole document.
    workers > 1: that many processes (the records do not depend on the order they finish in)."""
    path = Path(out_json)
    doc = json.loads(path.read_text()) if path.exists() else {}
    doc.setdefault("generated", {"count": generated, "seed": seed})
    doc.setdefault("flights", {})
    say = progress or (lambda m: None)
    todo = scene_list if scene_list is not None else scenes(generated, seed, bundled)
    doc["scenes"] = sorted(set(doc.get("scenes", [])) | {label for label, _ in todo},
                           key=lambda n: (n not in BUNDLED, n))
    jobs = [(f"{label}|{name}", scene, var, rev)            # a configuration on every scene, then the next
            for name, var, rev in configurations(keys) for label, scene in todo
            if f"{label}|{name}" not in doc["flights"]]

    def done(key, rec):
        doc["flights"][key] = rec
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(doc, indent=1, sort_keys=True))
        label, name = key.split("|", 1)
        say(f"  {label:<18} {name:<26} {_verdict(rec):<13} "
            f"min dist {_fmt(rec['min_distance_m'], '.4f')}  h_min {_fmt(rec['min_h'], '.3f')}  "
            f"track {_fmt(rec['max_tracking_error_m'], '.3f')}  ({rec['wall_s']:.0f} s)"
            + (f"  {rec['error']}" if rec.get("error") else ""))

    if workers <= 1:
        for key, scene, var, rev in jobs:
            done(key, fly(scene, var, rev))
        return doc
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=int(workers)) as pool:
        futures = {pool.submit(fly, scene, var, rev): key for key, scene, var, rev in jobs}
        for f in as_completed(futures):
            done(futures[f], f.result())
    return doc


def _fmt(v, f: str) -> str:
    if v is None:
        return "-"
    if f == "ms":
        return f"{1e3 * v:.0f}"
    if f == "":
        return "yes" if v else "no"
    return format(v, f)


def aggregate(doc: dict, config: str, labels) -> dict:
    """Over the scenes `labels`: success count, medians of the figures, the smallest min distance and h_min."""
    recs = [doc["flights"].get(f"{n}|{config}") for n in labels]
    recs = [r for r in recs if r is not None and r.get("applicable", True)]

    def med(k):
        v = [r[k] for r in recs if r.get(k) is not None]
        return float(np.median(v)) if v else None

    def low(k):
        v = [r[k] for r in recs if r.get(k) is not None]
        return float(min(v)) if v else None

    return {"n": len(recs), "success": sum(bool(r["success"]) for r in recs),
            "safe": sum(bool(r["safe"]) for r in recs), "min_distance_m": low("min_distance_m"),
            "median_min_distance_m": med("min_distance_m"), "min_h": low("min_h"),
            "median_tracking_error_m": med("max_tracking_error_m"), "median_planning_s": med("planning_time_s"),
            "errors": sum(bool(r.get("error")) for r in recs)}


def _agg_cells(a: dict) -> list[str]:
    if not a["n"]:
        return ["-"] * 6
    return [f"{a['success']}/{a['n']}", f"{a['safe']}/{a['n']}", _fmt(a["min_distance_m"], ".4f"),
            _fmt(a["min_h"], ".3f"), _fmt(a["median_tracking_error_m"], ".3f"), _fmt(a["median_planning_s"], "ms")]


def unflown(doc: dict) -> list[tuple[str, int]]:
    """(configuration, scenes flown) of every configuration not flown on every scene of `doc`."""
    labels = doc["scenes"]
    out = []
    for name, _, _ in configurations():
        k = sum(f"{n}|{name}" in doc["flights"] for n in labels)
        if k < len(labels):
            out.append((name, k))
    return out


def _verdict(r: dict) -> str:
    """A flight in one word: ok, collided (independent distance < 0), unsafe, not completed, or n/a
    (a planner-side deviation on a scene planned in 3D: not flown)."""
    if not r.get("applicable", True):
        return "n/a"
    if r.get("error"):
        return "error"
    if r["success"]:
        return "ok"
    if r.get("min_distance_m") is not None and r["min_distance_m"] < 0.0:
        return "collided"
    return "unsafe" if not r["safe"] else "not completed"


def effects(doc: dict, labels) -> list[str]:
    """Markdown lines: per configuration, the scenes whose verdict differs from the default's
    (``scene: default -> this``) and the change of the median min distance (this - default)."""
    lines = ["", "## What changes against the default", "",
             "Scenes whose outcome differs from the default's (ok / collided: independent distance < 0 / unsafe: "
             "h_co < 0 or thrust or control lost / not completed: safe but the task not done) and the change of "
             "the median min distance over the scenes it applies to (this configuration minus the default "
             "on the same scenes).", "",
             "| configuration | outcome changed on | median min distance change [m] |", "|---|---|---|"]
    for name in ["paper"] + [f"revert:{k}" for k in variants.KEYS]:
        same = [n for n in labels if doc["flights"].get(f"{n}|{name}", {}).get("applicable", True)]
        base = aggregate(doc, "default", same)["median_min_distance_m"]
        flown = sum(f"{n}|{name}" in doc["flights"] for n in labels)
        if not flown:
            continue
        changed = [] if flown == len(labels) else [f"(flown on {flown}/{len(labels)} scenes)"]
        for n in labels:
            r, d = doc["flights"].get(f"{n}|{name}"), doc["flights"].get(f"{n}|default")
            if r is not None and d is not None and r.get("applicable", True) and _verdict(r) != _verdict(d):
                changed.append(f"{n}: {_verdict(d)} -> {_verdict(r)}")
        med = aggregate(doc, name, same)["median_min_distance_m"]
        delta = "-" if med is None or base is None else f"{med - base + 0.0:+.4f}".replace("-0.0000", "+0.0000")
        lines.append(f"| {name.replace('revert:', 'reverted: ')} | {'; '.join(changed) or 'none'} | {delta} |")
    return lines


def _cell(text: str) -> str:
    """`text` in a Markdown table cell (| escaped)."""
    return text.replace("|", "\\|")


def markdown(doc: dict, command: str | None = None) -> str:
    """docs/fidelity.md from the document of :func:`run` (`command`: default doc['command'])."""
    command = command or doc.get("command", "sqam fidelity")
    labels = doc["scenes"]
    bundled = [n for n in labels if n in BUNDLED]
    family = [n for n in labels if n not in BUNDLED]
    g = doc.get("generated", {})
    lines = [
        "# Fidelity: the default against the paper, deviation by deviation (issue 18)",
        "",
        f"Generated by `{command}` (sqam_tools/fidelity.py; the raw figures: `docs/fidelity.json`). "
        "Every figure except the planning time is deterministic and a test re-flies a subset and compares "
        "(`python/tests/test_fidelity.py`).",
        "",
        "Each mission (`sqam run`, the scenario's own disturbance, noise seed 1) is flown with the **paper** "
        "variant (`--variant paper`: the published method as written, sqam_tools/variant.py), the **default**, "
        "and the default with **one deviation reverted** (the paper's behaviour for that item only). "
        f"Scenes: the bundled ones ({', '.join(bundled) or 'none'}) and a generated family "
        f"({len(family)} scenes of `sqam_tools.scenes`, scene i: family i % 4, seed {g.get('seed')} + i // 4, "
        "as `sqam sweep generated`; no setting was tuned on these seeds).",
        "",
        "Columns per scene set: success (task completed: safe, not stopped, returned, ring passed) and safe "
        "(h_co > 0, independent 3D distance > 0, thrusts within limits, control kept) as counts; the smallest "
        "independent min distance [m] and h_min over the set; the median of the max tracking error |p - p_t| "
        "[m]; the median planning time [ms] (wall clock, loaded machine).",
        "",
    ]
    head = ("| configuration | bundled: success | safe | min dist [m] | h_min | track [m] | plan [ms] "
            "| family: success | safe | min dist [m] | h_min | track [m] | plan [ms] |")
    lines += [head, "|" + "---|" * 13]
    names = ["paper", "default"] + [f"revert:{k}" for k in variants.KEYS]
    for name in names:
        if not any(f"{n}|{name}" in doc["flights"] for n in labels):
            continue
        row = [name.replace("revert:", "default, reverted: ")] + _agg_cells(aggregate(doc, name, bundled)) + \
            _agg_cells(aggregate(doc, name, family))
        lines.append("| " + " | ".join(row) + " |")
    missing = unflown(doc)
    if missing:
        lines += ["", f"**Not flown yet** (`{command}` resumes the study where it stopped and re-renders this "
                      "page): " + ", ".join(f"`{n}` ({k}/{len(labels)} scenes)" for n, k in missing) + "."]
    lines += effects(doc, labels)
    if doc.get("notes"):
        lines += ["", "## Reading the table", "", doc["notes"].rstrip()]
    lines += ["", "## The deviations", "",
              "| key | default | paper | note |", "|---|---|---|---|"]
    for d in variants.DEVIATIONS:
        lines.append(f"| `{d.key}` | {_cell(d.default)} | {_cell(d.paper)} | {_cell(d.note or '-')} |")
    lines += ["", "Not reverted (no alternative implemented, or no change of the method):", ""]
    lines += [f"* **{k}**: {v}" for k, v in variants.NOT_REVERTED]
    lines += ["", "## Per scene", ""]
    for name in names:
        present = [n for n in labels if f"{n}|{name}" in doc["flights"]]
        if not present:
            continue
        lines += [f"### {name}", "", "| scene | " + " | ".join(h for _, h, _ in FIGURES) + " | note |",
                  "|" + "---|" * (len(FIGURES) + 2)]
        for n in present:
            r = doc["flights"][f"{n}|{name}"]
            cells = [_fmt(r.get(k), f) for k, _, f in FIGURES]
            note = r.get("error") or ("stopped (hold)" if r.get("stopped") else "")
            if not r.get("applicable", True):
                note = "not applicable: a planner-side deviation, and the scene is planned in 3D (no paper counterpart)"
            lines.append(f"| {n} | " + " | ".join(cells) + f" | {note} |")
        lines.append("")
    return "\n".join(lines) + "\n"


def write(doc: dict, md_path, json_path=None, command: str | None = None) -> Path:
    """Render `doc` to `md_path` (and store it, with `command`, in `json_path`)."""
    if command:
        doc["command"] = command
    if json_path is not None:
        Path(json_path).write_text(json.dumps(doc, indent=1, sort_keys=True))
    p = Path(md_path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(markdown(doc))
    return p


def differences(new: dict, old: dict) -> list[str]:
    """The deterministic figures (FIGURES less WALL_CLOCK) on which two records of one flight
    differ by more than one unit of the table's last digit (booleans and counts: at all)."""
    out = []
    for k, _, f in FIGURES:
        if k in WALL_CLOCK:
            continue
        a, b = new.get(k), old.get(k)
        if f in ("", "d") or a is None or b is None:
            if a != b:
                out.append(f"{k}: {a!r} != {b!r}")
        elif abs(float(a) - float(b)) > 10.0 ** -int(f[1:-1]):
            out.append(f"{k}: {a!r} != {b!r}")
    if bool(new.get("error")) != bool(old.get("error")):
        out.append(f"error: {new.get('error')!r} != {old.get('error')!r}")
    return out


__all__ = ["BUNDLED", "FIGURES", "GENERATED_COUNT", "GENERATED_SEED", "aggregate", "configurations", "differences",
           "effects", "fly", "markdown", "run", "scenes", "unflown", "write"]
