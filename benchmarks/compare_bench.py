"""Before/after comparison of two builds of a C++ benchmark binary, in the same run.

    python benchmarks/compare_bench.py BASE_BINARY NEW_BINARY [--rounds 5]

Runs the two binaries alternately (BASE, NEW, BASE, NEW, ...) so that both see the same machine
load, parses their `NAME median X p90 Y p99 Z max W UNIT` lines (the format of
bench_geometry.cpp), and prints, for every line name present in both, the median over rounds of
each figure and the ratio BASE / NEW of the medians (> 1: NEW is faster). Lines only one binary
prints are listed with '-' for the other. Nothing here is a test.

Typical use (issue #2): build the old main's benchmark into build/base, this tree's into
build/bench (both with -DSQAM_BUILD_BENCHMARKS=ON, Release), then
    python benchmarks/compare_bench.py build/base/benchmarks/bench_geometry build/bench/benchmarks/bench_geometry
"""
from __future__ import annotations

import argparse
import re
import statistics
import subprocess

LINE = re.compile(r"^(?P<name>.+?)\s+median\s+(?P<median>\S+)\s+p90\s+(?P<p90>\S+)\s+p99\s+(?P<p99>\S+)\s+max\s+(?P<max>\S+)\s+(?P<unit>\S+)\s*$")


def run(binary: str) -> dict[str, dict[str, float]]:
    out = subprocess.run([binary], check=True, capture_output=True, text=True).stdout
    rows = {}
    for line in out.splitlines():
        m = LINE.match(line.strip())
        if m:
            rows[m["name"].strip()] = {k: float(m[k]) for k in ("median", "p90", "p99")} | {"unit": m["unit"]}
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base")
    ap.add_argument("new")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    runs = {"base": [], "new": []}
    for _ in range(args.rounds):
        runs["base"].append(run(args.base))
        runs["new"].append(run(args.new))
    names = list(dict.fromkeys([n for r in runs["base"] + runs["new"] for n in r]))

    def agg(which, name, key):
        vals = [r[name][key] for r in runs[which] if name in r]
        return statistics.median(vals) if vals else None

    print(f"{args.rounds} alternating rounds; medians over rounds of each binary's median / p90 / p99")
    print(f"{'operation':<46} {'base med':>9} {'new med':>9} {'ratio':>6}  {'base p90':>9} {'new p90':>9}  {'base p99':>9} {'new p99':>9}")
    for n in names:
        b, w = agg("base", n, "median"), agg("new", n, "median")
        unit = next(r[n]["unit"] for r in runs["base"] + runs["new"] if n in r)

        def f(v):
            return f"{v:9.1f}" if v is not None else f"{'-':>9}"

        ratio = f"{b / w:6.2f}" if b and w else f"{'-':>6}"
        print(f"{n:<46} {f(b)} {f(w)} {ratio}  {f(agg('base', n, 'p90'))} {f(agg('new', n, 'p90'))}  "
              f"{f(agg('base', n, 'p99'))} {f(agg('new', n, 'p99'))}  {unit}")


if __name__ == "__main__":
    main()
