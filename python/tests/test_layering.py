"""One-way layering of the Python package (issue 15 item 3, CONTRIBUTING.md "Layers").

The numpy reference is an oracle: ``sqam_tools.reference`` imports the standard library, numpy,
scipy and qpsolvers (its QP step) only, never the product, and the product (every other module
of ``sqam_tools``) never imports the reference. Parity adapters between the two live in the
tests. Checked with ``ast`` over the source of every module, imports inside functions included,
relative imports resolved against the importing module's package, plus ``importlib.import_module``
/ ``__import__`` calls with a literal name.
"""
from __future__ import annotations

import ast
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
