"""Benchmark: the planar planner's time, two versions of the package interleaved in one run.

Run::

    python benchmarks/bench_planner2d_ab.py --old /tmp/lean_main --new /tmp/lean_branch --repeats 20
    python benchmarks/bench_planner2d_ab.py --repeats 20          # the installed package alone

``--old`` / ``--new``: directories put first on PYTHONPATH of one worker process each (a "lean
tree": an installed ``sqam_tools`` with another checkout's python/, config/ and built ``_core``
copied over it); without them, a worker runs the package this interpreter imports. Each worker
plans ``plan(scenario, planner="2d", compute_metrics=False)`` when asked; the driver alternates
the workers plan by plan (old, new, then new, old, ...) after 3 warm-up plans each, so both see
the same load. What is timed: the plan's own ``timing["planning_cpu_s"]`` (thread CPU of the
checks, the global route and the local planner; YAML loading and metrics outside), p50 / p90;
the 1-minute load average is printed before and after (thread CPU, too, grows with the load:
compare the columns of one run). The goal (issue 19): <= 13 ms at p50 on lab, tree, pillars.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys

import numpy as np

WORKER = """
import sys
from sqam_tools.planner import plan
from sqam_tools.scenario import load_scenario
scenes = {}
for line in sys.stdin:
    name = line.strip()
    if not name:
        break
    sc = scenes.get(name) or scenes.setdefault(name, load_scenario(name))
    print(plan(sc, planner="2d", compute_metrics=False).timing["planning_cpu_s"], flush=True)
"""


class _Worker:
    def __init__(self, tree: str | None):
        env = dict(os.environ)
        if tree:
            env["PYTHONPATH"] = os.pathsep.join([tree, *filter(None, [env.get("PYTHONPATH")])])
        self.p = subprocess.Popen([sys.executable, "-c", WORKER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  text=True, env=env)

    def plan(self, name: str) -> float:
        self.p.stdin.write(name + "\n")
        self.p.stdin.flush()
        line = self.p.stdout.readline()
        if not line:
            raise RuntimeError(f"worker failed on {name!r}")
        return float(line)

    def close(self):
        self.p.stdin.write("\n")
        self.p.stdin.flush()
        self.p.wait()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", help="PYTHONPATH directory of the 'old' package (omit: time --new alone)")
    ap.add_argument("--new", help="PYTHONPATH directory of the 'new' package (default: this interpreter's)")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--scenarios", nargs="*", default=["lab", "tree", "pillars"])
    args = ap.parse_args(argv)
    workers = {"new": _Worker(args.new)}
    if args.old:
        workers = {"old": _Worker(args.old), **workers}
    load0 = os.getloadavg()[0]
    res = {}
    for name in args.scenarios:
        for w in workers.values():
            for _ in range(3):
                w.plan(name)
        t = {k: [] for k in workers}
        for r in range(args.repeats):
            for k in (list(workers) if r % 2 == 0 else list(workers)[::-1]):
                t[k].append(1e3 * workers[k].plan(name))
        res[name] = t
    load1 = os.getloadavg()[0]
    for w in workers.values():
        w.close()
    print(f"load average (1 min) {load0:.2f} before, {load1:.2f} after; {args.repeats} interleaved repeats; "
          "thread CPU [ms]")
    print(f"{'scenario':<9} | " + " | ".join(f"{k + ' p50':>8} {'p90':>6}" for k in workers)
          + (" | new/old" if "old" in workers else ""))
    for name, t in res.items():
        row = " | ".join(f"{np.median(v):8.1f} {np.percentile(v, 90):6.1f}" for v in t.values())
        ratio = f" | {np.median(t['new']) / np.median(t['old']):7.2f}" if "old" in t else ""
        print(f"{name:<9} | {row}{ratio}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
