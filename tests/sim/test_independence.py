"""The simulator shares only geometric primitives with the estimators it judges: no module of
``pgnss_graph.sim`` imports the correction, perception, navigation or evaluation code."""

import ast
from pathlib import Path

import pgnss_graph.sim as sim

FORBIDDEN = ("pgnss_graph.citymodel.reflection", "pgnss_graph.citymodel.visibility",
             "pgnss_graph.citymodel.scan_matching", "pgnss_graph.citymodel.calibration",
             "pgnss_graph.perception", "pgnss_graph.navigation", "pgnss_graph.estimators",
             "pgnss_graph.evaluation", "pgnss_graph.analysis", "pgnss_graph.factors",
             "pgnss_graph.lidar", "pgnss_graph.pipeline", "pgnss_graph.methods")


def _imports(path: Path) -> set[str]:
    pkg = "pgnss_graph.sim"
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = pkg.rsplit(".", node.level - 1)[0] if node.level else ""
            mod = f"{base}.{node.module}" if node.level and node.module else (node.module or base)
            out.add(mod)
            out |= {f"{mod}.{a.name}" for a in node.names}
    return out


def test_sim_imports_no_correction_code():
    files = sorted(Path(sim.__file__).parent.glob("*.py"))
    assert len(files) > 8
    seen = set()
    for f in files:
        imps = _imports(f)
        seen |= imps
        bad = sorted(i for i in imps if i.startswith(FORBIDDEN))
        assert not bad, f"{f.name} imports {bad}"
    # The parser resolves relative imports (it sees the geometry the simulator does share).
    assert "pgnss_graph.citymodel.mesh" in seen and "pgnss_graph.frames" in seen
