"""The public API: what ``pgnss_graph`` exports resolves, importing it stays light, the README's
example runs, and nothing outside the package reaches for private names.

Private names (a leading underscore) are a module's own business: the notebooks, the examples
and the benchmarks use none, and a test may use those of the module it tests only (the tests
mirror the package: ``tests/estimators/test_observability.py`` tests
``pgnss_graph/estimators/observability.py``).
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _private_uses(source: str) -> list[tuple[int, str]]:
    """(line, 'module.name') of private names taken from pgnss_graph: imported, or read as an
    attribute of a name bound to a pgnss_graph module."""
    tree = ast.parse(source)
    out = []
    aliases: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "pgnss_graph":
            parts = node.module.split(".")
            for p in parts:
                if p.startswith("_") and not p.startswith("__"):
                    out.append((node.lineno, node.module))
            for a in node.names:
                if a.name.startswith("_") and not a.name.startswith("__"):
                    out.append((node.lineno, f"{node.module}.{a.name}"))
                else:
                    aliases[a.asname or a.name] = f"{node.module}.{a.name}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "pgnss_graph":
                    if any(p.startswith("_") and not p.startswith("__") for p in a.name.split(".")):
                        out.append((node.lineno, a.name))
                    aliases[a.asname or a.name.split(".")[0]] = a.name if a.asname else "pgnss_graph"
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                and node.attr.startswith("_") and not node.attr.startswith("__")):
            out.append((node.lineno, f"{aliases[node.value.id]}.{node.attr}"))
    return out


def _own_module(test_file: Path) -> str | None:
    """The module a test file tests: tests/a/test_b.py -> pgnss_graph.a.b."""
    rel = test_file.relative_to(ROOT / "tests")
    if not rel.name.startswith("test_"):
        return None
    return ".".join(["pgnss_graph", *rel.parts[:-1], rel.name[5:-3]])


def _sources():
    for p in sorted((ROOT / "notebooks").glob("*.ipynb")):
        nb = json.loads(p.read_text())
        code = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
        code = "\n".join(ln for ln in code.splitlines() if not ln.lstrip().startswith(("%", "!")))
        yield p, code, None
    for folder in ("examples", "benchmarks"):
        for p in sorted((ROOT / folder).glob("*.py")):
            yield p, p.read_text(), None
    for p in sorted((ROOT / "tests").rglob("*.py")):
        yield p, p.read_text(), _own_module(p)


def test_the_scanner_finds_private_names():
    src = ("import pgnss_graph as pg\nfrom pgnss_graph.pipeline import _graph_result, RunPipeline\n"
           "from pgnss_graph.open3d_loader import open3d\nimport pgnss_graph._secret\nx = pg._API\n"
           "from pgnss_graph import analysis as A\ny = A._fmt(1)\nz = pg.load_dataset\n")
    found = _private_uses(src)
    assert [n for _, n in found] == ["pgnss_graph.pipeline._graph_result", "pgnss_graph._secret",
                                     "pgnss_graph._API", "pgnss_graph.analysis._fmt"]


def test_nothing_outside_the_package_uses_private_names():
    bad = []
    for path, src, own in _sources():
        for line, name in _private_uses(src):
            if own is not None and (name == own or name.startswith(own + ".")):
                continue  # a module's own test
            bad.append(f"{path.relative_to(ROOT)}:{line}: {name}")
    assert not bad, "private names used outside their module:\n" + "\n".join(bad)


def test_every_exported_name_resolves_and_import_is_light():
    code = ("import sys, pgnss_graph as pg\n"
            "heavy = [m for m in ('gtsam', 'open3d') if m in sys.modules]\n"
            "assert not heavy, heavy\n"
            "missing = [n for n in pg.__all__ if getattr(pg, n, None) is None]\n"
            "assert not missing, missing\n"
            "print(len(pg.__all__))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert int(r.stdout.strip()) >= 15


def readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    m = re.search(r"## Python API.*?```python\n(.*?)```", text, re.S)
    assert m, "README.md has no '## Python API' section with a python block"
    return m.group(1)


def test_the_readme_example_is_short():
    lines = [ln for ln in readme_example().splitlines() if ln.strip() and not ln.strip().startswith("#")]
    assert len(lines) <= 12


@pytest.mark.slow
def test_the_readme_example_runs(tmp_path):
    r = subprocess.run([sys.executable, "-c", readme_example()], capture_output=True, text=True, timeout=1200,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    got = re.findall(r"([0-9.]+) m", r.stdout)
    assert len(got) >= 2 and all(float(x) < 3.0 for x in got), r.stdout  # metres of error on the short drive
