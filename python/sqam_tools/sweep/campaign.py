"""The campaign: the jobs on a local process pool or a Dask cluster (:func:`execute`), a whole
sweep with resume (:func:`sweep`), its summary from runs.csv (:func:`summarize_dir`) and the
replay of one run (:func:`replay`)."""
from __future__ import annotations

import json
import os
import shlex
import time
from pathlib import Path
from typing import Callable

from .jobs import jobs_for, prepare, run_one
from .rows import RowWriter, read_rows
from .summary import plot, summarize


def _worker_env():
    # one BLAS thread per worker process: the workers already fill the cores
    for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(k, "1")


def execute(jobs: list[dict], on_row: Callable[[dict], None], workers: int | None = None,
            scheduler: str | None = None) -> None:
    """Run the jobs, calling on_row(row) in this process as each finishes (any order)."""
    if not jobs:
        return
    if scheduler:
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise ValueError("--scheduler needs Dask distributed: pip install 'sqam-tools[sweep]' "
                             "(or: pip install 'dask[distributed]')") from None
        with Client(scheduler) as client:
            futures = [client.submit(run_one, j, pure=False) for j in jobs]
            try:
                for fut in as_completed(futures):
                    on_row(fut.result())
            finally:
                client.cancel(futures)
        return
    workers = workers or os.cpu_count() or 1
    if workers == 1:
        for j in jobs:
            on_row(run_one(j))
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed as cf_completed

    _worker_env()
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(run_one, j) for j in jobs]
        try:
            for fut in cf_completed(futures):
                on_row(fut.result())
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def sweep(scenario, runs: int, out_dir, seed0: int = 0, ranges=None, workers: int | None = None,
          scheduler: str | None = None, resume: bool = False, duration: float | None = None,
          settle: float | None = None, check_every: int = 20, progress=None, timing: str | None = None,
          variant: str = "default") -> dict:
    """Run (or resume) a campaign of `runs` runs; rows go to out_dir/runs.csv; returns the summary.
    timing: 'feasible' or 'paper' for every run (None: the scenario's); variant: 'default' or
    'paper' for every run (sqam_tools.variant)."""
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ValueError(f"--runs = {runs!r} must be a positive integer")
    raw, rng_cfg, name = prepare(scenario, ranges)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "runs.csv"
    meta_path = out / "sweep.json"
    meta = {"scenario": str(scenario), "scenario_name": name, "seed0": int(seed0), "ranges": rng_cfg,
            "duration_override": duration, "settle_override": settle, "check_every": int(check_every),
            "timing_override": timing, "variant": variant}
    if csv_path.exists() and csv_path.stat().st_size > 0:
        if not resume:
            raise ValueError(f"{csv_path} exists: pass --resume to continue that sweep, or another --out")
        if meta_path.exists():
            old = json.loads(meta_path.read_text())
            for k in ("scenario_name", "seed0", "ranges", "duration_override", "settle_override", "check_every",
                      "timing_override", "variant"):
                if old.get(k, "default" if k == "variant" else None) != json.loads(json.dumps(meta[k])):
                    raise ValueError(f"--resume: {k} = {meta[k]!r} differs from the interrupted sweep's "
                                     f"{old.get(k)!r} ({meta_path})")
    meta_path.write_text(json.dumps(meta, indent=1))
    done = {r["run"] for r in read_rows(csv_path, repair=True)}
    todo = [i for i in range(runs) if i not in done]
    say = progress or (lambda m: None)
    say(f"sweep {name}: {runs} runs, {len(done)} already done, {len(todo)} to fly -> {csv_path}")
    writer = RowWriter(csv_path)
    t0, count = time.perf_counter(), [0]

    def on_row(row):
        writer.write(row)
        count[0] += 1
        k = count[0]
        if k == 1 or k % max(1, len(todo) // 20) == 0 or k == len(todo):
            el = time.perf_counter() - t0
            say(f"  {k}/{len(todo)} runs in {el:.0f} s (run {row['run']}: {row['outcome']}"
                f"{', safe' if row.get('safe') else ''}; eta {el / k * (len(todo) - k):.0f} s)")

    try:
        execute(jobs_for(raw, rng_cfg, seed0, todo, duration, settle, check_every, timing, variant=variant), on_row,
                workers, scheduler)
    finally:
        writer.close()
    rows = [r for r in read_rows(csv_path) if r["run"] < runs]
    summary = summarize(rows, replay=replay_command(scenario, seed0, ranges, duration, settle, check_every, timing,
                                                    variant), expected_runs=runs)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    plot(rows, out / "histograms.png", title=f"sqam sweep {name}: {len(rows)} runs")
    return summary


def summarize_dir(out_dir, runs: int | None = None) -> dict:
    """Recompute summary.json and histograms.png of a sweep directory from its runs.csv (no
    flight): after an interrupted sweep, or for a runs.csv of an older sqam."""
    out = Path(out_dir)
    meta_path = out / "sweep.json"
    if not (out / "runs.csv").exists() or not meta_path.exists():
        raise ValueError(f"--summarize: {out} holds no sweep (runs.csv and sweep.json)")
    meta = json.loads(meta_path.read_text())
    rows = read_rows(out / "runs.csv", strict=False)
    if runs is not None:
        rows = [r for r in rows if r["run"] < runs]
    rows.sort(key=lambda r: r["run"])
    cmd = replay_command(meta["scenario"], meta["seed0"], None, meta.get("duration_override"),
                         meta.get("settle_override"), meta.get("check_every", 20), meta.get("timing_override"),
                         meta.get("variant", "default"))
    doc = summarize(rows, replay=cmd, expected_runs=runs)
    done = {r["run"] for r in rows}
    doc["complete_prefix"] = next(i for i in range(len(done) + 1) if i not in done)  # runs 0..k-1 all present
    (out / "summary.json").write_text(json.dumps(doc, indent=1))
    plot(rows, out / "histograms.png", title=f"sqam sweep {meta.get('scenario_name', '')}: {len(rows)} runs")
    return doc


def replay_command(scenario, seed0, ranges=None, duration=None, settle=None, check_every=20, timing=None,
                   variant: str = "default") -> str:
    parts = ["sqam", "sweep", str(scenario), "--seed0", str(int(seed0))]
    if ranges is not None and not isinstance(ranges, dict):
        parts += ["--ranges", str(ranges)]
    if duration is not None:
        parts += ["--duration", repr(float(duration))]
    if settle is not None:
        parts += ["--settle", repr(float(settle))]
    if check_every != 20:
        parts += ["--check-every", str(int(check_every))]
    if timing is not None:
        parts += ["--timing", str(timing)]
    if variant != "default":
        parts += ["--variant", str(variant)]
    return " ".join(shlex.quote(p) for p in parts) + " --only {index}"


def replay(scenario, index: int, seed0: int = 0, ranges=None, duration=None, settle=None, check_every=20,
           timing=None, variant: str = "default") -> dict:
    """The row of run `index` of a sweep, flown alone."""
    raw, rng_cfg, _ = prepare(scenario, ranges)
    return run_one(jobs_for(raw, rng_cfg, seed0, [index], duration, settle, check_every, timing, variant=variant)[0])
