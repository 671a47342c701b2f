"""No assertion on wall or CPU time anywhere in ``tests/`` (issue 16): speed is measured by
``benchmarks/``, which print figures and ratios against a baseline measured in the same run.

A timed assertion fails on a busy machine for reasons that have nothing to do with a change.
The scanner reads every test module's syntax tree and flags an ``assert`` that orders (<, <=,
>, >=) a value that is a time measurement: a name assigned from ``time.perf_counter()``,
``time.time()``, ``time.monotonic()`` or ``time.process_time()`` (directly or through other
such names), or a name, attribute or key that says latency, elapsed, runtime, wall time,
throughput or real-time factor.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

TESTS = Path(__file__).resolve().parent
CLOCKS = {"perf_counter", "perf_counter_ns", "time", "time_ns", "monotonic", "monotonic_ns", "process_time",
          "process_time_ns", "thread_time"}
WORDS = re.compile(r"latency|elapsed|runtime|wall_?time|cpu_?time|perf_counter|seconds_per|per_second|"
                   r"throughput|real_?time_factor|speed_?up", re.I)
ORDER = (ast.Lt, ast.LtE, ast.Gt, ast.GtE)


def _is_clock_call(node: ast.AST) -> bool:
    if not isinstance(node, ast.Call):
        return False
    f = node.func
    name = f.attr if isinstance(f, ast.Attribute) else (f.id if isinstance(f, ast.Name) else "")
    base = f.value.id if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) else ""
    return name in CLOCKS and (base in ("time", "") or name != "time")


def _names(node: ast.AST) -> set[str]:
    return {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}


def timed_assertions(source: str) -> list[int]:
    """Line numbers of asserts that order a time measurement."""
    tree = ast.parse(source)
    timing: set[str] = set()
    changed = True
    while changed:  # names computed from clocks, or from such names, to a fixed point
        changed = False
        for node in ast.walk(tree):
            if isinstance(node, (ast.Assign, ast.AugAssign, ast.AnnAssign)) and node.value is not None:
                clocky = any(_is_clock_call(n) for n in ast.walk(node.value)) or bool(_names(node.value) & timing)
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                for t in targets:
                    for n in _names(t):
                        if clocky and n not in timing:
                            timing.add(n)
                            changed = True
    bad = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Assert):
            continue
        for cmp in (n for n in ast.walk(node.test) if isinstance(n, ast.Compare)):
            if not any(isinstance(op, ORDER) for op in cmp.ops):
                continue
            parts = [cmp.left, *cmp.comparators]
            words = set()
            for p in parts:
                for n in ast.walk(p):
                    if isinstance(n, ast.Name):
                        words.add(n.id)
                    elif isinstance(n, ast.Attribute):
                        words.add(n.attr)
                    elif isinstance(n, ast.Constant) and isinstance(n.value, str):
                        words.add(n.value)
                    elif _is_clock_call(n):
                        words.add("perf_counter")
            if words & timing or any(WORDS.search(w) for w in words):
                bad.append(node.lineno)
                break
    return bad


def test_the_scanner_catches_timed_assertions():
    src = '''
import time
def test_a():
    t0 = time.perf_counter()
    work()
    dt = time.perf_counter() - t0
    assert dt < 0.5
def test_b(m):
    assert m["fgo"]["epoch_latency_p95_ms"] <= 50.0
def test_c(est):
    assert (est.latency_s < 0.5).all()
def test_d(r):
    assert r.runtime_s > 0 and r.n > 1
def test_fine(est, m):
    assert est.latency_s.shape == (4,) and m["duration_s"] <= 420
    assert abs(est.clk_s - 1e-4) < 1e-9
'''
    assert timed_assertions(src) == [7, 9, 11, 13]


def test_no_test_asserts_on_time():
    found = {}
    for p in sorted(TESTS.rglob("*.py")):
        if p.name == Path(__file__).name:
            continue
        lines = timed_assertions(p.read_text())
        if lines:
            found[str(p.relative_to(TESTS.parent))] = lines
    assert not found, f"timed assertions (move them to benchmarks/): {found}"
