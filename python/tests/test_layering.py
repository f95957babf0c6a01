"""One-way layering of the Python package (issue 15 item 3, CONTRIBUTING.md "Layers").

The numpy reference is an oracle: ``sqam_tools.reference`` imports the standard library, numpy,
scipy and qpsolvers (its QP step) only, never the product, and the product (every other module
of ``sqam_tools``) never imports the reference. Parity adapters between the two live in the
tests. Checked with ``ast`` over the source of every module, imports inside functions included,
relative imports resolved against the importing module's package, plus ``importlib.import_module``
/ ``__import__`` calls with a literal name.

Also here: no module reaches into another object's bound C++ object (``X._core`` / ``X._impl``
with X not ``self``; the owners expose ``.core``), and nothing shipped (cpp/src, cpp/include,
bindings/) includes from benchmarks/ (benchmark hooks live in the optional ``sqam_tools._bench``).
"""
from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest

PKG_DIR = Path(__file__).resolve().parents[1] / "sqam_tools"
PKG = "sqam_tools"
REF = "sqam_tools.reference"
#: What the reference may import besides the standard library and itself.
REF_THIRD_PARTY = {"numpy", "scipy", "qpsolvers"}


def _module_name(path: Path) -> tuple[str, bool]:
    """(dotted module name, is a package __init__) of a file under PKG_DIR."""
    parts = list(path.relative_to(PKG_DIR.parent).with_suffix("").parts)
    is_pkg = parts[-1] == "__init__"
    if is_pkg:
        parts = parts[:-1]
    return ".".join(parts), is_pkg


def _resolve(module: str, is_pkg: bool, node) -> list[tuple[str, str]]:
    """Absolute names an import node brings in, each with its source text: for
    ``from X import a`` both X and X.a (``a`` may be a submodule)."""
    text = ast.unparse(node)
    if isinstance(node, ast.Import):
        return [(a.name, text) for a in node.names]
    if node.level:
        base = module.split(".") if is_pkg else module.split(".")[:-1]
        up = node.level - 1
        if up > len(base) - 1:
            return [("<relative import above the top package>", text)]
        base = base[: len(base) - up] if up else base
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module
    return [(target, text)] + [(f"{target}.{a.name}", text) for a in node.names if a.name != "*"]


def imports_of(source: str, module: str, is_pkg: bool = False) -> list[tuple[str, str]]:
    """Every (absolute module name, source text) imported anywhere in `source`."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            out += _resolve(module, is_pkg, node)
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if name in ("import_module", "__import__"):
                out.append((node.args[0].value, ast.unparse(node)))
    return out


def _under(name: str, pkg: str) -> bool:
    return name == pkg or name.startswith(pkg + ".")


def violations(source: str, module: str, is_pkg: bool = False) -> list[str]:
    """The layering rule broken by one module's source (empty: none)."""
    bad = []
    in_ref = _under(module, REF)
    seen = set()
    for name, text in imports_of(source, module, is_pkg):
        n = len(bad)
        if text in seen:
            continue
        if in_ref:
            top = name.split(".")[0]
            if name.startswith("<") or (_under(name, PKG) and not _under(name, REF)):
                bad.append(f"{module}: the reference imports the product: {text!r} ({name})")
            elif top != PKG and top not in REF_THIRD_PARTY and top not in sys.stdlib_module_names:
                bad.append(f"{module}: the reference imports {top!r} (numpy/scipy/qpsolvers only): {text!r}")
        elif _under(name, REF):
            bad.append(f"{module}: the product imports the reference: {text!r} ({name})")
        if len(bad) > n:
            seen.add(text)  # one line per import statement
    return bad


def _modules():
    files = sorted(PKG_DIR.rglob("*.py"))
    return [(p, *_module_name(p)) for p in files]


def test_the_walk_sees_the_whole_package():
    names = {m for _, m, _ in _modules()}
    assert {PKG, REF, f"{REF}.model", f"{REF}.planner", f"{PKG}.planner.plan", f"{PKG}.envelope"} <= names
    assert len(names) > 30


def test_the_checker_catches_each_kind_of_import():
    """The rule's own check on synthetic modules (so a resolver bug cannot pass everything)."""
    product = [("from ..reference.planner import Geometry", "sqam_tools.planner.plan", False),
               ("from .. import reference", "sqam_tools.planner.local", False),
               ("def f():\n    from .reference.control import step", "sqam_tools.envelope", False),
               ("import sqam_tools.reference.model as rm", "sqam_tools.cli", False),
               ("from sqam_tools import reference", "sqam_tools.sweep", False),
               ("from . import reference", "sqam_tools", True),
               ("importlib.import_module('sqam_tools.reference')", "sqam_tools.mission", False)]
    reference = [("from ..poses import pose2", "sqam_tools.reference.geometry", False),
                 ("from ..config import load_config", "sqam_tools.reference.model", False),
                 ("def f():\n    from ..geometry import critical_proxy", "sqam_tools.reference.control", False),
                 ("from .. import _core", "sqam_tools.reference", True),
                 ("import sqam_tools.model", "sqam_tools.reference.model", False),
                 ("import yaml", "sqam_tools.reference.model", False)]
    for src, mod, pkg in product + reference:
        assert violations(src, mod, pkg), (src, mod)
    allowed = [("from .model import rotation_zyx", "sqam_tools.reference.control", False),
               ("from .geometry import closest_points", "sqam_tools.reference", True),
               ("import numpy as np\nfrom scipy.integrate import quad\nimport math", "sqam_tools.reference.model", False),
               ("from .poses import pose3", "sqam_tools.geometry", False),
               ("from ..geometry import Superquadric", "sqam_tools.planner.plan", False)]
    for src, mod, pkg in allowed:
        assert not violations(src, mod, pkg), (src, mod)


@pytest.mark.parametrize("path,module,is_pkg", _modules(), ids=[m for _, m, _ in _modules()])
def test_layering(path, module, is_pkg):
    bad = violations(path.read_text(), module, is_pkg)
    assert not bad, "\n".join(bad)


# -- no reach-throughs into another object's bound C++ object ------------------------------------
#: The private attribute under which each wrapper class keeps its bound C++ object
#: (AerialManipulator, Controller: ``_core``; Superquadric: ``_impl``). Everyone else goes through
#: the owner's public accessor (``.core``).
BOUND_ATTRS = {"_core", "_impl"}


def reach_throughs(source: str) -> list[str]:
    """Every ``X._core`` / ``X._impl`` in `source` where X is not ``self`` (line: expression)."""
    bad = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Attribute) and node.attr in BOUND_ATTRS:
            if not (isinstance(node.value, ast.Name) and node.value.id == "self"):
                bad.append(f"line {node.lineno}: {ast.unparse(node)}")
    return bad


def test_the_reach_through_check_catches_each_form():
    caught = ["am._core.allocation(phi)", "x = getattr(sq, 'q').a._impl", "f(sq_a._impl, pose)",
              "[s._impl for s in shapes]", "ctrl._core.num_obstacles", "self.am._core", "obj()._core"]
    for src in caught:
        assert reach_throughs(src), src
    allowed = ["self._core = _core.ControllerCore(s)", "self._impl.eval(p, 0, None)", "from . import _core",
               "_core.Plant(am.core, sc)", "sq.core", "'am._core in a string'"]
    for src in allowed:
        assert not reach_throughs(src), src


@pytest.mark.parametrize("path,module,is_pkg", _modules(), ids=[m for _, m, _ in _modules()])
def test_no_reach_through_bound_objects(path, module, is_pkg):
    bad = reach_throughs(path.read_text())
    assert not bad, f"{module} reaches into another object's bound C++ object (use its .core):\n" + "\n".join(bad)


# -- nothing shipped includes from benchmarks/ ---------------------------------------------------
ROOT = PKG_DIR.parents[1]
#: The sources of the library and of the shipped extension module _core.
SHIPPED_SOURCES = ("cpp/src", "cpp/include", "bindings")
_INCLUDE = re.compile(r'^[ \t]*#[ \t]*include[ \t]*([<"])([^">]+)[">]', re.M)


def benchmark_includes(path: Path, text: str) -> list[str]:
    """The #include lines of `text` (the file at `path`) that reach into benchmarks/."""
    bench = (ROOT / "benchmarks").resolve()
    bad = []
    for m in _INCLUDE.finditer(text):
        name = m.group(2)
        targets = [(path.parent / name).resolve()] if m.group(1) == '"' else []
        targets.append((ROOT / name).resolve())  # a path from the repository root, either form
        if any(t == bench or bench in t.parents for t in targets) or name.startswith("benchmarks/"):
            bad.append(m.group(0).strip())
    return bad


def _shipped_sources():
    return [p for d in SHIPPED_SOURCES for p in sorted((ROOT / d).rglob("*"))
            if p.suffix in (".cpp", ".hpp", ".h", ".cc", ".in")]


def test_the_include_check_catches_benchmark_includes():
    b = ROOT / "bindings" / "x.cpp"
    assert benchmark_includes(b, '#include "../benchmarks/geometry_timing.hpp"\n')
    assert benchmark_includes(b, '  #  include <benchmarks/wcet_sequences.hpp>\n')
    assert benchmark_includes(ROOT / "cpp" / "src" / "x.cpp", '#include "../../benchmarks/a.hpp"\n')
    assert not benchmark_includes(b, '#include "bind.hpp"\n#include <sqam/proximity.hpp>\n// "../benchmarks/x"\n')


def test_nothing_shipped_includes_from_benchmarks():
    files = _shipped_sources()
    assert any(p.name == "module.cpp" for p in files) and any(p.name == "controller.cpp" for p in files)
    bad = [f"{p.relative_to(ROOT)}: {line}" for p in files for line in benchmark_includes(p, p.read_text())]
    assert not bad, "shipped sources include from benchmarks/ (benchmark hooks go in sqam_tools._bench):\n" + \
        "\n".join(bad)


def test_the_wheel_builds_no_benchmark_module():
    """The wheel's CMake defines leave SQAM_BUILD_BENCHMARKS off (its default), and _core's sources
    are the bindings/ folder only."""
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

    defines = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["scikit-build"]["cmake"]["define"]
    assert str(defines.get("SQAM_BUILD_BENCHMARKS", "OFF")).upper() in ("OFF", "FALSE", "0")
    assert re.search(r'option\(SQAM_BUILD_BENCHMARKS "[^"]*" OFF\)', (ROOT / "CMakeLists.txt").read_text())
    bind_cmake = (ROOT / "bindings" / "CMakeLists.txt").read_text()
    assert "benchmarks" not in bind_cmake


# -- the real-time core does not depend on the simulation library ---------------------------------
#: The sources of sqam_sim (sqam::sim) are the sim/ folders; everything else in cpp/src and
#: cpp/include/sqam is the core (or the planar planning code, which the core does not include either).
SIM_DIRS = ("cpp/src/sim", "cpp/include/sqam/sim")
_SIM_INCLUDE = re.compile(r'^[ \t]*#[ \t]*include[ \t]*[<"](?:\.\./)*(?:sqam/)?sim/[A-Za-z0-9_]+\.hpp[">]', re.M)


def test_the_core_includes_no_simulation_header():
    sim_dirs = [ROOT / d for d in SIM_DIRS]
    assert all(d.is_dir() for d in sim_dirs) and (ROOT / "cpp/include/sqam/sim/plant.hpp").exists()
    core = [p for d in ("cpp/src", "cpp/include") for p in sorted((ROOT / d).rglob("*"))
            if p.suffix in (".cpp", ".hpp") and not any(d in p.parents for d in sim_dirs)]
    assert any(p.name == "controller.cpp" for p in core) and any(p.name == "dense_qp.hpp" for p in core)
    assert not any(p.name in ("plant.cpp", "closed_loop.hpp") for p in core)
    assert _SIM_INCLUDE.search('#include <sqam/sim/plant.hpp>\n') and _SIM_INCLUDE.search('#include "../sim/closed_loop.hpp"')
    bad = [str(p.relative_to(ROOT)) for p in core if _SIM_INCLUDE.search(p.read_text())]
    assert not bad, f"core sources include the simulation library's headers: {bad}"
    cmake = (ROOT / "CMakeLists.txt").read_text()
    assert re.search(r"add_library\(sqam_sim STATIC \$\{SQAM_SIM_SOURCES\}\)", cmake)
    # the core's sources are cpp/src's top level (not recursive), the simulation's cpp/src/sim
    assert re.search(r"file\(GLOB SQAM_SOURCES CONFIGURE_DEPENDS \$\{CMAKE_CURRENT_SOURCE_DIR\}/cpp/src/\*\.cpp\)", cmake)
    assert re.search(r"file\(GLOB SQAM_SIM_SOURCES CONFIGURE_DEPENDS \$\{CMAKE_CURRENT_SOURCE_DIR\}/cpp/src/sim/\*\.cpp\)", cmake)
    assert re.search(r"target_link_libraries\(sqam_sim PUBLIC sqam\)", cmake)
    assert not re.search(r"target_link_libraries\(sqam\b[^)]*sqam_sim", cmake)


def test_the_package_reads_plant_conditions_not_the_deprecated_scenario():
    # _core.Scenario is kept for outside callers only (an alias of _core.PlantConditions); the
    # package itself uses the name that says what it holds (issue 15 item 8).
    old = re.compile(r"\b_core\s*\.\s*Scenario\b")
    assert old.search("x = _core.Scenario()") and not old.search("_core.PlantConditions()")
    bad = [str(p.relative_to(ROOT)) for p in sorted(PKG_DIR.rglob("*.py")) if old.search(p.read_text())]
    assert not bad, f"modules still use the deprecated _core.Scenario: {bad}"
