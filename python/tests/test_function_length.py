"""No function over MAX_LINES lines (issue 15, "Must hold"): in cpp/, bindings/ and python/sqam_tools
outside the numpy reference. Python: ``ast`` spans (signature to last line, nested functions
counted in their parent). C++: a brace-matching scan over the source with comments, preprocessor lines,
string and character literals blanked: a ``{`` outside any function whose preceding text ends like a function
head (``) [const] [noexcept] [override] [-> T]`` or a constructor's initializer list) opens a
function, which ends at its matching ``}``; lambdas count in the function that holds them.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MAX_LINES = 120
#: Files other engineers are changing now (issue 15 items 1-2); a function of theirs that still
#: breaks the rule is listed here by (file, name) so that the list can only shrink: an entry that
#: no longer violates fails the test too.
KNOWN: set = set()  # (file, name) pairs; a set, not {} (the stale check subtracts sets)


# -- Python ------------------------------------------------------------------------------------
def python_functions(source: str):
    """(name, first line, number of lines) of every function and method in `source`."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node.name, node.lineno, node.end_lineno - node.lineno + 1


def _python_files():
    pkg = ROOT / "python" / "sqam_tools"
    return [p for p in sorted(pkg.rglob("*.py")) if "reference" not in p.relative_to(pkg).parts]


# -- C++ -----------------------------------------------------------------------------------------
_LITERAL = re.compile(r'(?m:^[ \t]*#[^\n]*)|//[^\n]*|/\*.*?\*/|R"(?P<d>[^(\s]*)\(.*?\)(?P=d)"|"(?:\\.|[^"\\\n])*"|\'(?:\\.|[^\'\\\n])*\'',
                      re.S)
_SCOPE = re.compile(r"\b(namespace|class|struct|union|enum)\b[^;{}()]*$|\bextern\s*$")
_HEAD = re.compile(r"\)\s*(const\b\s*)?(noexcept\b\s*(\([^()]*\))?\s*)?(override\b\s*|final\b\s*)*"
                   r"(->\s*[\w:<>,\s*&]+)?$")
_INIT_LIST = re.compile(r"\)\s*(noexcept\b\s*)?:(?!:)\s*[\w:]+\s*[({].*[)}]$", re.S)
_INIT_OPEN = re.compile(r"\)\s*(noexcept\b\s*)?:(?!:)\s*[\w:]+\s*[({]")  # inside an initializer list


def function_name(head: str) -> str:
    """`Class::name` of a C++ function head (template arguments dropped)."""
    m = re.search(r"([\w~]+(?:<[^<>]*>)?(?:::[\w~]+(?:<[^<>]*>)?)*)\s*$", head.split("(")[0])
    return re.sub(r"<[^<>]*>", "", m.group(1)) if m else head


def _blank(text: str) -> str:
    """`text` with comments and literals replaced by spaces (newlines kept: line numbers hold)."""
    return _LITERAL.sub(lambda m: re.sub(r"[^\n]", " ", m.group(0)), text)


def cpp_functions(source: str):
    """(head, first line, number of lines) of every function body in `source` (see the module doc)."""
    text = _blank(source)
    stack = []        # one entry per open brace: 'fn', 'scope', 'init' or 'other'
    start = 0         # where the text before the next brace starts (after the last ; { or })
    fn_open = None    # (head, first line) of the function being read
    depth_fn = None
    i = 0
    while i < len(text):
        c = text[i]
        if c == "{":
            head = text[start:i].strip()
            if fn_open is None and (not stack or stack[-1] == "scope"):
                if _SCOPE.search(head) or head.startswith("extern"):
                    stack.append("scope")
                elif _INIT_OPEN.search(head) and not _INIT_LIST.search(head):
                    stack.append("init")  # a member's brace initializer: the head goes on
                    i += 1
                    continue
                elif _HEAD.search(head) or _INIT_LIST.search(head):
                    first = text.count("\n", 0, start + (len(text[start:i]) - len(text[start:i].lstrip()))) + 1
                    fn_open, depth_fn = (" ".join(head.split())[:240], first), len(stack)  # long template heads: the name comes last
                    stack.append("fn")
                else:
                    stack.append("other")
            else:
                stack.append("other")
            start = i + 1
        elif c == "}":
            kind = stack.pop() if stack else "other"
            if kind == "init":
                i += 1
                continue
            if kind == "fn" and len(stack) == depth_fn:
                last = text.count("\n", 0, i) + 1
                yield fn_open[0], fn_open[1], last - fn_open[1] + 1
                fn_open = None
            start = i + 1
        elif c == ";" and (not stack or stack[-1] != "other" or fn_open is None):
            start = i + 1
        i += 1


def _cpp_files():
    out = []
    for d in ("cpp", "bindings"):
        out += [p for p in sorted((ROOT / d).rglob("*")) if p.suffix in (".cpp", ".hpp", ".h", ".cc")]
    return out


def _violations():
    bad = {}
    for p in _python_files():
        for name, line, n in python_functions(p.read_text()):
            if n > MAX_LINES:
                bad[(str(p.relative_to(ROOT)), name)] = (line, n)
    for p in _cpp_files():
        for head, line, n in cpp_functions(p.read_text()):
            if n > MAX_LINES:
                bad[(str(p.relative_to(ROOT)), function_name(head))] = (line, n)
    return bad


def test_the_scanners_measure_functions():
    py = "def f(x):\n    y = 1\n\n    return y\n\n\nclass A:\n    def g(self):\n        pass\n"
    assert sorted(python_functions(py)) == [("f", 1, 4), ("g", 8, 2)]
    cpp = ('namespace a {\nstruct S { int x; };\n// f() { not code\nint f(int x) noexcept {\n'
           '  auto l = [](int y) { return "}"; };\n  if (x) {\n    return 1;\n  }\n  return 0;\n}\n'
           'S::S(int v) : x_(v), y_{v} {\n  x_ = 1;\n}\nconst int k[] = {1, 2};\n'
           'void g(py::module_& m) {\n  m.def("h", [](int z) {\n    return z;\n  });\n}\n}  // namespace a\n')
    got = [(function_name(h), line, n) for h, line, n in cpp_functions(cpp)]
    assert got == [("f", 4, 7), ("S::S", 11, 3), ("g", 15, 5)], got
    assert function_name("template <int N, int M> void DenseQP<N, M>::finish(Result& out") == "DenseQP::finish"
    assert list(cpp_functions("template <int D>\nstruct T {\n  int f() const { return D; }\n};\n")) == \
        [("int f() const", 3, 1)]


def test_the_scan_sees_the_code_base():
    names = {function_name(h) for p in _cpp_files() for h, _, _ in cpp_functions(p.read_text())}
    assert {"Controller::step", "bind_model", "Plant::rhs", "DenseQP::solve_impl", "critical_proxy_impl"} <= names
    assert len(names) > 300
    assert sum(1 for p in _python_files() for _ in python_functions(p.read_text())) > 300


def test_no_function_over_the_limit():
    bad = _violations()
    new = {k: v for k, v in bad.items() if k not in KNOWN}
    assert not new, "functions over %d lines (split them into named pieces):\n" % MAX_LINES + "\n".join(
        f"{f}:{line} {name} ({n} lines)" for (f, name), (line, n) in sorted(new.items()))
    stale = KNOWN - set(bad)
    assert not stale, f"KNOWN lists functions that are now short enough; remove them: {sorted(stale)}"
