"""``sqam sweep --summarize --html``: an HTML summary page of a sweep directory, with the
histograms (plotly, interactive, plotly.js embedded) and the worst runs' 3D replays linked.

The worst runs are the runs named by summary.json's ``worst`` entries of the safety metrics
(:data:`WORST_KEYS`); each is flown again from its (seed0, index) draws (the sweep is
deterministic, so the flight is the one in runs.csv: the page says, per run, whether the
re-flown flight's figures (:data:`CHECKED`) equal the CSV row's exactly) and saved with its replay under
``replays/run_<index>/`` (trajectory.npz, summary.json, figures, replay.html).
"""
from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np

from . import sweep
from .replay import json_script, plotly_js

#: summary.json 'worst' entries whose runs get a replay (safety metrics; timing is not).
WORST_KEYS = ("min_h", "min_distance_m", "margin_low_N", "margin_high_N", "final_position_error_m")

#: The histogram panels (sweep.plot's).
PANELS = sweep.PANELS


#: Summary fields of a re-flown run compared with its runs.csv row (same names in both).
CHECKED = ("min_h", "thrust_min_N", "thrust_max_N", "min_distance_m", "final_position_error_m", "max_tracking_error_m")


def fly_again(meta: dict, index: int):
    """The MissionResult of run `index` of the sweep described by sweep.json's `meta`: the same
    job, draws and mission.run arguments as :func:`sweep.run_one` (sweep.job_scenario,
    sweep.run_kwargs). Raises ValueError when the draw does not plan (such runs have no replay)."""
    from . import mission
    from .scenario import load_scenario

    raw, rng_cfg, _ = sweep.prepare(meta["scenario"], meta["ranges"])
    job = sweep.jobs_for(raw, rng_cfg, meta["seed0"], [index], meta.get("duration_override"),
                         meta.get("settle_override"), meta.get("check_every", 20), meta.get("timing_override"))[0]
    sc_raw, params = sweep.job_scenario(job)
    return mission.run(load_scenario(sc_raw), **sweep.run_kwargs(job, params))


def write_summary_html(out_dir, doc: dict | None = None, worst_keys=WORST_KEYS, progress=None) -> Path:
    """out_dir/summary.html (and the worst runs' replays under out_dir/replays/)."""
    from .mission import save
    from .replay import write_run_replay

    say = progress or (lambda m: None)
    out = Path(out_dir)
    meta = json.loads((out / "sweep.json").read_text())
    if doc is None:
        doc = json.loads((out / "summary.json").read_text())
    rows = {r["run"]: r for r in sweep.read_rows(out / "runs.csv", strict=False)}
    worst = doc.get("worst", {})
    runs = []
    for k in worst_keys:
        w = worst.get(k)
        if w is not None and w["run"] not in runs:
            runs.append(w["run"])
    replays = {}
    for i in runs:
        say(f"  flying run {i} again for its replay ...")
        res = fly_again(meta, i)
        d = out / "replays" / f"run_{i}"
        save(res, d)
        write_run_replay(res, d)
        replays[i] = {"href": f"replays/run_{i}/replay.html", "safe": res.summary.safe,
                      "reproduced": i in rows and all(rows[i].get(c) == res.summary[c] for c in CHECKED)}
    page = _page(meta, doc, list(rows.values()), worst, worst_keys, replays)
    path = out / "summary.html"
    path.write_text(page, encoding="utf-8")
    return path


def _histograms(rows: list[dict]):
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    flown = [r for r in rows if r["outcome"] == "flown"]
    fig = make_subplots(rows=2, cols=3, subplot_titles=[label for _, label in PANELS],
                        horizontal_spacing=0.07, vertical_spacing=0.14)
    for n, (col, label) in enumerate(PANELS):
        x = np.array([r[col] for r in flown if r[col] is not None], float)
        if col == "step_p99_ns":
            x = x / 1e3
        rr, cc = divmod(n, 3)
        fig.add_trace(go.Histogram(x=x.tolist(), nbinsx=40, marker_color="#1f77b4", name=col, showlegend=False,
                                   hovertemplate=f"{label}: %{{x}}<br>runs: %{{y}}<extra></extra>"), row=rr + 1, col=cc + 1)
        if col in ("min_h", "margin_low_N", "margin_high_N", "min_distance_m"):
            fig.add_vline(x=0.0, line=dict(color="red", dash="dash", width=1), row=rr + 1, col=cc + 1)
    fig.update_layout(height=560, margin=dict(l=40, r=10, t=40, b=30), paper_bgcolor="white", bargap=0.02)
    return fig


def _page(meta, doc, rows, worst, worst_keys, replays) -> str:
    e = html.escape
    trs = []
    for k, w in worst.items():
        if w is None:
            continue
        r = replays.get(w["run"]) if k in worst_keys else None
        if r is None:
            link = "-"
        else:
            link = (f'<a href="{e(r["href"])}">run {w["run"]} replay</a>'
                    + ("" if r["reproduced"] else ' <span class="warn">(the re-flown run differs from runs.csv)</span>'))
        trs.append(f"<tr><td>{e(k)}</td><td class='v'>{w['value']:.6g}</td><td class='v'>{w['run']}</td>"
                   f"<td>{link}</td><td><code>{e(w['replay'])}</code></td></tr>")
    text = sweep.format_summary(doc)
    title = f"sqam sweep {meta.get('scenario_name', '')}: {doc.get('runs')} runs"
    fig = _histograms(rows).to_plotly_json()
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{e(title)}</title>
<style>
 body {{ font-family: system-ui, sans-serif; margin: 12px; color: #222; }}
 h1 {{ font-size: 18px; }} pre {{ font-size: 12px; background: #f6f6f6; padding: 8px; overflow: auto; }}
 table {{ border-collapse: collapse; font-size: 13px; }} td, th {{ border: 1px solid #ddd; padding: 3px 6px; }}
 td.v {{ text-align: right; font-variant-numeric: tabular-nums; }} .warn {{ color: #d62728; }}
</style>
<script type="text/javascript">{plotly_js()}</script>
</head><body>
<h1>{e(title)}</h1>
<pre>{e(text)}</pre>
<h2 style="font-size:15px">Worst runs</h2>
<table id="worst"><tr><th>metric</th><th>value</th><th>run</th><th>3D replay</th><th>replay command</th></tr>
{''.join(trs)}</table>
<h2 style="font-size:15px">Histograms (flown runs)</h2>
<div id="histograms"></div>
<script type="application/json" id="histogram-fig">{json_script(fig)}</script>
<script type="text/javascript">
 (function () {{ const F = JSON.parse(document.getElementById('histogram-fig').textContent);
   Plotly.newPlot('histograms', F.data, F.layout, {{responsive: true, displaylogo: false}})
     .then(function () {{ window.sqamSummaryReady = true; }}); }})();
</script>
</body></html>
"""
