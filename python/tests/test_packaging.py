"""Packaging promises: one version everywhere, shipped stubs, importable anywhere, CLI runs."""
from __future__ import annotations

import importlib.metadata
import json
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import sqam_tools

ROOT = Path(__file__).resolve().parents[2]


def cmake_version() -> str:
    text = (ROOT / "CMakeLists.txt").read_text()
    m = re.search(r"project\(sqam\s+VERSION\s+([0-9]+\.[0-9]+\.[0-9]+)", text)
    assert m, "CMakeLists.txt must declare project(sqam VERSION x.y.z)"
    return m.group(1)


def test_single_source_of_truth_for_the_version():
    v = cmake_version()
    assert ET.parse(ROOT / "package.xml").getroot().findtext("version") == v
    assert sqam_tools.__version__ == v  # compiled in from CMake
    assert importlib.metadata.version("sqam-tools") == v  # pyproject reads CMakeLists.txt
    assert 'dynamic = ["version"]' in (ROOT / "pyproject.toml").read_text()


def test_package_xml_is_format_3_cmake():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.find("export/build_type").text == "cmake"
    assert root.findtext("name") == "sqam"


def test_type_stubs_are_generated_and_shipped():
    stub = Path(sqam_tools.__file__).with_name("_core.pyi")
    assert stub.is_file(), "pybind11-stubgen output must be installed next to the extension"
    text = stub.read_text()
    for name in ("class Superquadric3", "class Superquadric2", "def closest_points", "def critical_proxy"):
        assert name in text


def test_import_from_any_directory(tmp_path):
    out = subprocess.run(
        [sys.executable, "-c", "import sqam_tools, sys; print(sqam_tools.__file__)"],
        cwd=tmp_path, capture_output=True, text=True, check=True,
    )
    assert "site-packages" in out.stdout or "dist-packages" in out.stdout


def test_cli_demo_writes_figure_and_summary(tmp_path):
    exe = Path(sys.executable).with_name("sqam")
    res = subprocess.run([str(exe), "demo", "--out", str(tmp_path)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "geometry_demo.png").stat().st_size > 10_000
    summary = json.loads((tmp_path / "geometry_demo.json").read_text())
    assert all(p["status"] == "solved" and p["distance_m"] > 0 for p in summary["pairs"])


def test_readme_starts_with_the_two_commands_and_ci_runs_the_test_one():
    lines = (ROOT / "README.md").read_text().splitlines()
    block = lines[lines.index("```bash") + 1 : lines.index("```")]
    cmds = [ln.split("#")[0].strip() for ln in block if ln.strip()]
    assert cmds == ["bash scripts/main.sh", "bash scripts/test.sh"]
    assert "bash scripts/test.sh" in (ROOT / ".ci" / "run").read_text()


def test_readme_python_examples_run(capsys):
    """The README's Python snippets are executed, so they cannot drift from the API."""
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert blocks
    for b in blocks:
        exec(compile(b, "README.md", "exec"), {})
    assert "solved" in capsys.readouterr().out
