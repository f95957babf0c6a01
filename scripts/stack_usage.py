#!/usr/bin/env python3
"""Worst-case stack of real-time entry points from GCC's call-graph dumps (docs/firmware.md).

A build with SQAM_STACK_USAGE=ON compiles the real-time core with ``-fstack-usage
-fcallgraph-info=su``: next to every object GCC writes ``<object>.ci``, a VCG graph whose nodes
are the functions of that translation unit with their frame size ("N bytes (static)") and
whose edges are the calls GCC emitted (after inlining). This script joins the graphs of a build
tree and, for each root, computes the worst-case cumulative stack

    stack(f) = frame(f) + max over callees c of stack(c)

and prints it with the path that attains it. What the graphs cannot bound is reported, never
silently dropped: calls into code outside the tree (libm, libc, libstdc++: counted with
``--external-frame`` bytes each, 0 by default), indirect calls, recursion and dynamic frames.
``--forbid NAME=REGEX`` fails when a root reaches a library callee matching REGEX (the allocator:
the graph then shows that the root's code, error branches included, never calls it directly).
With ``--limit NAME=BYTES`` the script fails (exit 1) when a root exceeds its limit or its
bound is not closed (indirect call, recursion, unbounded dynamic frame); with ``--warn-only``
it prints the same verdicts and exits 0 (SQAM_STACK_ASSERT=0 in scripts/cross_build.sh; CI asserts).

What the figure is: the largest sum of frames along one call chain of the graph GCC emitted,
i.e. an upper bound on the stack of the code compiled here (every branch counted, whether or
not it runs), plus ``--external-frame`` per library call. It is not a measurement of a run.

    python3 scripts/stack_usage.py build/ci-m7/CMakeFiles/sqam.dir \\
        --root 'step=sqam::Controller::step\\(' --root 'init=sqam::Controller::init\\(' \\
        [--limit step=4096 --limit init=8192 [--warn-only]]
"""
from __future__ import annotations

import argparse
import pathlib
import re
import sys
from dataclasses import dataclass, field

_NODE = re.compile(r'^node: \{ title: "((?:[^"\\]|\\.)*)" label: "((?:[^"\\]|\\.)*)"')
_EDGE = re.compile(r'^edge: \{ sourcename: "((?:[^"\\]|\\.)*)" targetname: "((?:[^"\\]|\\.)*)"')
_FRAME = re.compile(r"(\d+) bytes \(([a-z,]+)\)")
INDIRECT = "__indirect_call"


@dataclass
class Function:
    key: tuple[str, str]
    name: str              # the demangled signature GCC prints
    frame: int | None      # bytes; None = not compiled in this tree (external)
    qualifier: str = ""    # static | dynamic | dynamic,bounded
    callees: set = field(default_factory=set)


def _asm(title: str) -> str:
    """The assembler name of a node title (GCC prefixes some with "<source file>:")."""
    return title.rsplit(":", 1)[-1]


def _local(name: str) -> bool:
    """Internal linkage: the same assembler name may name different functions in two units."""
    return "_GLOBAL__N_" in name or name.startswith("_ZL") or "." in name


def _aliases(name: str) -> list[str]:
    """The name and the names of its alias bodies: complete-object constructors and destructors
    (C1, D1, D0) are emitted as aliases of the base-object ones (C2, D2)."""
    return [name, re.sub(r"C1(?=[EI])", "C2", name, count=1), re.sub(r"D[01](?=E)", "D2", name, count=1)]


def load(build: pathlib.Path) -> dict[tuple[str, str], Function]:
    """Parse every .ci below `build` into one graph keyed by (unit or '', assembler name)."""
    defined: dict[tuple[str, str], Function] = {}
    raw_edges: list[tuple[str, str, str]] = []
    labels: dict[str, str] = {}
    files = sorted(build.rglob("*.ci"))
    if not files:
        raise SystemExit(f"stack_usage: no .ci files below {build} (configure with -DSQAM_STACK_USAGE=ON)")
    for ci in files:
        unit = str(ci)
        for line in ci.read_text(errors="replace").splitlines():
            m = _NODE.match(line)
            if m:
                title, label = _asm(m.group(1)), m.group(2).replace('\\"', '"')
                parts = label.split("\\n")
                labels.setdefault(title, parts[0])
                fm = _FRAME.search(label)
                if fm:
                    key = (unit, title) if _local(title) else ("", title)
                    size, qual = int(fm.group(1)), fm.group(2)
                    old = defined.get(key)
                    if old is None or old.frame < size:  # a COMDAT compiled in several units: the larger
                        defined[key] = Function(key, parts[0], size, qual, old.callees if old else set())
                continue
            m = _EDGE.match(line)
            if m:
                raw_edges.append((unit, _asm(m.group(1)), _asm(m.group(2))))
    graph = dict(defined)

    def resolve(unit: str, title: str) -> tuple[str, str]:
        for name in _aliases(title):
            if (unit, name) in defined:
                return (unit, name)
            if ("", name) in defined:
                return ("", name)
        key = ("<external>", title)
        if key not in graph:
            graph[key] = Function(key, labels.get(title, title), None)
        return key

    for unit, src, dst in raw_edges:
        graph[resolve(unit, src)].callees.add(resolve(unit, dst))
    return graph


@dataclass
class Bound:
    total: int
    path: list          # [(name, frame)] root first
    externals: set      # names of library callees reached
    indirect: set       # functions making an indirect call
    recursive: set      # functions on a cycle
    dynamic: set        # functions with an unbounded dynamic frame

    @property
    def closed(self) -> bool:
        return not (self.indirect or self.recursive or self.dynamic)


def worst_case(graph: dict, root: tuple[str, str], external_frame: int) -> Bound:
    memo: dict = {}
    on_stack: set = set()
    bound = Bound(0, [], set(), set(), set(), set())

    def visit(key) -> tuple[int, list]:
        if key in memo:
            return memo[key]
        fn = graph[key]
        if fn.frame is None:
            if key[1] == INDIRECT:
                return (0, [("<indirect call>", 0)])
            bound.externals.add(fn.name)
            return (external_frame, [(fn.name + " [library]", external_frame)])
        if "dynamic" in fn.qualifier and "bounded" not in fn.qualifier:
            bound.dynamic.add(fn.name)
        on_stack.add(key)
        best = (0, [])
        for c in sorted(fn.callees):
            if c[1] == INDIRECT:
                bound.indirect.add(fn.name)
            if c in on_stack:
                bound.recursive.add(graph[c].name)
                continue
            sub = visit(c)
            if sub[0] > best[0]:
                best = sub
        on_stack.discard(key)
        memo[key] = (fn.frame + best[0], [(fn.name, fn.frame)] + best[1])
        return memo[key]

    bound.total, bound.path = visit(root)
    return bound


def short(name: str) -> str:
    """A signature without GCC's " [with T = ...]" expansion of its template arguments."""
    return re.sub(r" \[with [^\]]*\]", "", name)


def find_roots(graph: dict, pattern: str) -> list:
    rx = re.compile(pattern)
    return sorted(k for k, f in graph.items() if f.frame is not None and rx.search(f.name))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("build", type=pathlib.Path, help="build tree (searched for .ci files)")
    ap.add_argument("--root", action="append", required=True, metavar="NAME=REGEX",
                    help="a root: every compiled function whose signature matches REGEX")
    ap.add_argument("--limit", action="append", default=[], metavar="NAME=BYTES",
                    help="fail when root NAME needs more than BYTES or its bound is not closed")
    ap.add_argument("--external-frame", type=int, default=0, metavar="BYTES",
                    help="stack charged for each call into a library outside the tree (default 0)")
    ap.add_argument("--warn-only", action="store_true", help="print the --limit verdicts but exit 0")
    ap.add_argument("--forbid", action="append", default=[], metavar="NAME=REGEX",
                    help="fail when root NAME reaches a library callee whose signature matches REGEX "
                         "(e.g. the allocator); always asserted, also with --warn-only")
    ap.add_argument("--path", action="store_true", help="print the whole worst path")
    args = ap.parse_args(argv)

    graph = load(args.build)
    limits = {}
    for item in args.limit:
        name, _, value = item.partition("=")
        limits[name] = int(value)
    forbid = {}
    for item in args.forbid:
        name, _, pattern = item.partition("=")
        forbid[name] = re.compile(pattern)
    failed = False
    for item in args.root:
        name, _, pattern = item.partition("=")
        keys = find_roots(graph, pattern)
        if not keys:
            print(f"stack {name}: no compiled function matches {pattern!r}")
            failed = True
            continue
        for key in keys:
            b = worst_case(graph, key, args.external_frame)
            fn = graph[key]
            print(f"stack {name}: {b.total} B worst case ({fn.frame} B own frame, {len(b.path)} deep) "
                  f"-- {short(fn.name)}")
            shown = b.path if args.path else sorted(b.path, key=lambda p: -p[1])[:5]
            label = "path" if args.path else "largest frames on the path"
            print(f"  {label}: " + "; ".join(f"{short(n)} {f} B" for n, f in shown))
            if b.externals:
                print(f"  library callees (charged {args.external_frame} B each): " + ", ".join(sorted(map(short, b.externals))))
            for what, names in (("indirect calls in", b.indirect), ("recursion through", b.recursive),
                                ("unbounded dynamic frame in", b.dynamic)):
                if names:
                    print(f"  NOT BOUNDED: {what} " + ", ".join(sorted(map(short, names))))
            if name in limits:
                ok = b.total <= limits[name] and b.closed
                verdict = "ok" if ok else "EXCEEDED" if b.closed else "bound not closed"
                note = " (not asserted: --warn-only)" if args.warn_only and not ok else ""
                print(f"  limit {limits[name]} B: {verdict}{note}")
                failed |= not ok and not args.warn_only
            if name in forbid:
                hits = sorted(short(n) for n in b.externals if forbid[name].search(n))
                if b.indirect:
                    print("  forbidden callees: cannot tell (indirect calls)")
                    failed = True
                elif hits:
                    print("  FORBIDDEN callees reached: " + ", ".join(hits))
                    failed = True
                else:
                    print("  forbidden callees: none reached")
    unknown = (set(limits) | set(forbid)) - {r.partition("=")[0] for r in args.root}
    if unknown:
        print("stack: --limit/--forbid for unknown roots: " + ", ".join(sorted(unknown)))
        failed = True
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
