"""The firmware measurement scripts (docs/firmware.md) on inputs whose answer is known.

scripts/stack_usage.py on a hand-written GCC call graph (frames, cross-unit calls, a COMDAT
compiled twice, same-named internal functions in two units, an indirect call, recursion), and
on a real one compiled here with -fstack-usage -fcallgraph-info=su (its frames checked against
the .su file GCC writes beside it). The cross builds themselves run in scripts/cross_build.sh.
"""
from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses resolve annotations through sys.modules
    spec.loader.exec_module(mod)
    return mod


stack = load_script("stack_usage")


def node(title, label, frame=None, qual="static"):
    size = f"\\n{frame} bytes ({qual})" if frame is not None else ""
    shape = "" if frame is not None else " shape : ellipse"
    return f'node: {{ title: "{title}" label: "{label}\\nx.cpp:1:1{size}"{shape} }}'


def edge(a, b):
    return f'edge: {{ sourcename: "{a}" targetname: "{b}" label: "x.cpp:2:2" }}'


def write_graph(tmp_path: Path) -> Path:
    # unit a: step (100) -> phase1 (300) -> leaf (40); step -> helper (internal, 500 here)
    #         step -> shared (COMDAT, 64 here) -> sin (library)
    # unit b: phase1's definition is in a; phase2 (200) -> leaf; helper (internal, 8 here);
    #         shared (COMDAT, 96 here: the larger counts); loop -> loop (recursion);
    #         cb (16) -> indirect call
    # make (8, unit a) -> S::S() complete-object constructor C1, defined in b as its alias C2
    # under a "<file>:" prefixed title (48)
    a = [node("_Z4stepv", "int step()", 100), node("_Z6phase1v", "int phase1()", 300),
         node("_Z4leafv", "int leaf()"), node("_ZL6helperv", "int helper()", 500),
         node("_Z6sharedv", "int shared()", 64), node("sin", "double sin(double)"),
         edge("_Z4stepv", "_Z6phase1v"), edge("_Z6phase1v", "_Z4leafv"),
         edge("_Z4stepv", "_ZL6helperv"), edge("_Z4stepv", "_Z6sharedv"), edge("_Z6sharedv", "sin"),
         node("_Z4makev", "int make()", 8), node("_ZN1SC1Ev", "S::S()"), edge("_Z4makev", "_ZN1SC1Ev")]
    b = [node("_Z4leafv", "int leaf()", 40), node("_Z6phase2v", "int phase2()", 200),
         node("_ZL6helperv", "int helper()", 8), node("_Z6sharedv", "int shared()", 96),
         node("_Z4loopv", "int loop()", 24), node("_Z2cbv", "int cb()", 16),
         node("__indirect_call", "Indirect Call Placeholder"),
         edge("_Z6phase2v", "_Z4leafv"), edge("_Z4loopv", "_Z4loopv"), edge("_Z2cbv", "__indirect_call"),
         node("/src/b.cpp:_ZN1SC2Ev", "S::S()", 48)]
    d = tmp_path / "objs"
    d.mkdir()
    for name, lines in (("a", a), ("b", b)):
        (d / f"{name}.cpp.o.ci").write_text(f'graph: {{ title: "{name}.cpp"\n' + "\n".join(lines) + "\n}\n")
    return d


def test_worst_case_follows_the_deepest_path_across_units(tmp_path):
    g = stack.load(write_graph(tmp_path))
    (root,) = stack.find_roots(g, r"int step\(")
    b = stack.worst_case(g, root, external_frame=0)
    # max(phase1 300 + leaf 40, helper of unit a 500, shared 96 + sin 0) = 500
    assert b.total == 100 + 500
    assert [n for n, _ in b.path] == ["int step()", "int helper()"]
    assert b.externals == {"double sin(double)"} and b.closed
    # the library call charged 600 B makes the shared() branch the worst: 100 + 96 + 600
    assert stack.worst_case(g, root, external_frame=600).total == 796


def test_prefixed_titles_and_constructor_aliases_resolve(tmp_path):
    g = stack.load(write_graph(tmp_path))
    b = stack.worst_case(g, stack.find_roots(g, r"int make\(")[0], 0)
    assert b.total == 8 + 48 and not b.externals


def test_unbounded_graphs_are_reported(tmp_path):
    g = stack.load(write_graph(tmp_path))
    loop = stack.worst_case(g, stack.find_roots(g, r"int loop\(")[0], 0)
    cb = stack.worst_case(g, stack.find_roots(g, r"int cb\(")[0], 0)
    assert loop.recursive == {"int loop()"} and not loop.closed
    assert cb.indirect == {"int cb()"} and not cb.closed


def test_limits_are_opt_in_and_fail_when_exceeded(tmp_path, capsys):
    d = str(write_graph(tmp_path))
    assert stack.main([d, "--root", r"step=int step\("]) == 0
    assert stack.main([d, "--root", r"step=int step\(", "--limit", "step=600"]) == 0
    assert stack.main([d, "--root", r"step=int step\(", "--limit", "step=599"]) == 1
    assert stack.main([d, "--root", r"cb=int cb\(", "--limit", "cb=4096"]) == 1  # bound not closed
    assert stack.main([d, "--root", r"none=no_such_function\("]) == 1
    assert "EXCEEDED" in capsys.readouterr().out
    # --warn-only: the same verdict printed, exit 0 (SQAM_STACK_ASSERT=0 in scripts/cross_build.sh)
    assert stack.main([d, "--root", r"step=int step\(", "--limit", "step=599", "--warn-only"]) == 0
    assert "limit 599 B: EXCEEDED (not asserted: --warn-only)" in capsys.readouterr().out


def test_forbidden_library_callees_are_found_through_the_graph(tmp_path, capsys):
    d = str(write_graph(tmp_path))
    # step -> shared -> sin: sin is reached two calls down, helper/leaf reach no library
    assert stack.main([d, "--root", r"step=int step\(", "--forbid", r"step=\bsin\("]) == 1
    assert "FORBIDDEN callees reached: double sin(double)" in capsys.readouterr().out
    assert stack.main([d, "--root", r"step=int step\(", "--forbid", r"step=malloc", "--warn-only"]) == 0
    assert stack.main([d, "--root", r"p=int phase2\(", "--forbid", r"p=\bsin\("]) == 0
    # an indirect call could reach anything: not provable
    assert stack.main([d, "--root", r"cb=int cb\(", "--forbid", r"cb=malloc"]) == 1


@pytest.mark.skipif(shutil.which("g++") is None, reason="needs g++")
def test_a_real_gcc_call_graph(tmp_path):
    src = tmp_path / "t.cpp"
    src.write_text(
        "__attribute__((noinline)) int leaf(int x) { volatile char b[200]; b[x & 7] = 1; return b[3]; }\n"
        "__attribute__((noinline)) int mid(int x) { volatile char b[1000]; b[x & 7] = 1; return leaf(x) + b[1]; }\n"
        "int top(int x) { return mid(x) + leaf(x + 1); }\n")
    subprocess.run(["g++", "-O2", "-c", "-fstack-usage", "-fcallgraph-info=su", str(src), "-o",
                    str(tmp_path / "t.o")], check=True, cwd=tmp_path)
    g = stack.load(tmp_path)
    frame = {f.name.split("(")[0].split()[-1]: f.frame for f in g.values() if f.frame is not None}
    b = stack.worst_case(g, stack.find_roots(g, r"top\(")[0], 0)
    assert b.total == frame["top"] + frame["mid"] + frame["leaf"]
    assert frame["mid"] >= 1000 and frame["leaf"] > 0  # (x86-64 leaves keep part of theirs in the red zone)
    # the .ci frames are the ones of GCC's per-function .su table ("file:line:col:name<TAB>bytes<TAB>kind")
    su = {}
    for line in (tmp_path / "t.su").read_text().splitlines():
        where, size, _kind = line.split("\t")
        su[where.split(":")[-1].split("(")[0].split()[-1]] = int(size)
    assert {k: su[k] for k in ("top", "mid", "leaf")} == {k: frame[k] for k in ("top", "mid", "leaf")}

