"""Shared fixtures: the real sample data in ../shared/data (tests skip cleanly without it)."""

from __future__ import annotations

from pathlib import Path

import pytest

DATA_DIR = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data").resolve()


def data_path(*parts: str) -> Path:
    """Path into the shared sample data; skips the calling test when it is absent."""
    p = DATA_DIR.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"sample data not available: {p}")
    return p


@pytest.fixture
def tst_files():
    d = data_path("hk-tst-20190428")
    return {"obs": d / "COM3_190428_124409.obs", "nav": [d / "hksc1180.19n", d / "hksc1180.19b"],
            "truth": d / "groundTruth_TST.csv"}


@pytest.fixture
def fake_simulator(monkeypatch) -> list:
    """``sim.simulate`` replaced by one that writes an empty data set: the list of folders it
    was asked for (how many times the cache simulated)."""
    import pgnss_graph.sim.simulate as sim

    calls: list = []

    def fake_simulate(sc, out, progress):
        calls.append(out)
        out.mkdir()
        (out / "summary.json").write_text("{}")

    monkeypatch.setattr(sim, "simulate", fake_simulate)
    return calls
