"""The runs.csv rows of a sweep: the columns, their text form (:func:`format_row` /
:func:`parse_row`, exact round trip), reading a possibly interrupted file (:func:`read_rows`)
and appending one fsync'ed row per finished run (:class:`RowWriter`)."""
from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import Any, Iterable

PARAM_COLUMNS = ("obstacle_max_shift_m", "start_dx_m", "start_dy_m", "start_dpsi_rad", "target_dx_m", "target_dy_m",
                 "target_dheading_rad", "mass_error", "inertia_error", "wind_N", "wind_dir_rad", "gust_peak_N",
                 "gust_dir_rad", "gust_start_s", "gust_duration_s", "noise_position_std", "noise_attitude_std",
                 "measurement_delay_s", "noise_seed")
RESULT_COLUMNS = ("outcome", "message", "plan_status", "plan_reached", "success", "safe", "h_nonneg", "thrust_ok",
                  "ring_passed", "returned", "task_completed",
                  "min_h", "thrust_min_N", "thrust_max_N", "margin_low_N", "margin_high_N", "min_distance_m",
                  "plan_min_distance_m", "final_position_error_m", "max_tracking_error_m", "statuses",
                  "stopped", "hold_reason", "hold_at_s", "hold_drift_m", "held_safely", "preflight_ok",
                  "preflight_disturbance_N", "preflight_authority_N")
TIMING_COLUMNS = ("step_p50_ns", "step_p99_ns", "step_max_ns", "planning_time_s", "simulation_wall_s", "wall_s")
COLUMNS = ("run", "seed0", "scene") + PARAM_COLUMNS + RESULT_COLUMNS + TIMING_COLUMNS
BOOL_COLUMNS = {"plan_reached", "success", "safe", "h_nonneg", "thrust_ok", "ring_passed", "returned", "task_completed",
                "stopped", "held_safely", "preflight_ok"}
INT_COLUMNS = {"run", "seed0", "noise_seed"}
STR_COLUMNS = {"scene", "outcome", "message", "plan_status", "statuses", "hold_reason"}


def format_row(row: dict) -> list[str]:
    out = []
    for c in COLUMNS:
        v = row.get(c)
        if v is None:
            out.append("")
        elif c in BOOL_COLUMNS:
            out.append("1" if v else "0")
        elif isinstance(v, float):
            out.append(repr(float(v)))  # round-trips exactly (float(): numpy scalars repr as np.float64(...))
        else:
            out.append(str(v))
    return out


def parse_row(fields: list[str]) -> dict:
    row: dict[str, Any] = {}
    for c, v in zip(COLUMNS, fields):
        if v == "":
            row[c] = None
        elif c in BOOL_COLUMNS:
            row[c] = v == "1"
        elif c in INT_COLUMNS:
            row[c] = int(v)
        elif c in STR_COLUMNS:
            row[c] = v
        else:
            row[c] = float(v)
    return row


def read_rows(path: str | os.PathLike, repair: bool = False, strict: bool = True) -> list[dict]:
    """Rows of a sweep CSV (first row per run index). A last line without its newline is an
    unfinished write: it is ignored and, with repair=True, cut from the file. strict=False reads
    a file of an older sqam whose columns are a subset of today's (the missing ones are None);
    appending (resume) needs strict."""
    p = Path(path)
    if not p.exists():
        return []
    data = p.read_bytes()
    end = data.rfind(b"\n") + 1
    if end < len(data) and repair:
        with open(p, "r+b") as fh:
            fh.truncate(end)
            fh.flush()
            os.fsync(fh.fileno())
    text = data[:end].decode("utf-8", errors="replace")
    reader = csv.reader(io.StringIO(text, newline=""))
    header = next(reader, None)
    if header is None:
        return []
    if tuple(header) != COLUMNS and (strict or not set(header) <= set(COLUMNS)):
        raise ValueError(f"{p}: header does not match this sqam version's sweep columns; use another --out"
                         + ("" if strict else f" (unknown: {sorted(set(header) - set(COLUMNS))})"))
    rows, seen = [], set()
    for fields in reader:
        if len(fields) != len(header):
            continue
        try:
            named = dict(zip(header, fields))
            row = parse_row([named.get(c, "") for c in COLUMNS])
        except ValueError:
            continue
        if row["run"] in seen:
            continue
        seen.add(row["run"])
        rows.append(row)
    return rows


class RowWriter:
    """Appends one CSV row per finished run: written, flushed and fsync'ed before returning."""

    def __init__(self, path: Path):
        self.path = Path(path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self.fh = open(self.path, "a", newline="", encoding="utf-8")
        self.w = csv.writer(self.fh, lineterminator="\n")
        if new:
            self.w.writerow(COLUMNS)
            self._sync()

    def _sync(self):
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def write(self, row: dict):
        self.w.writerow(format_row(row))
        self._sync()

    def close(self):
        self.fh.close()


def rows_equal(a: dict, b: dict, ignore: Iterable[str] = TIMING_COLUMNS) -> bool:
    """Same row except the wall-clock columns (compared as written to the CSV)."""
    ig = set(ignore)
    fa, fb = format_row(a), format_row(b)
    return all(x == y for c, x, y in zip(COLUMNS, fa, fb) if c not in ig)
