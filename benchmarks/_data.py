"""The data set the LiDAR benchmarks read: a simulated folder given on the command line, or the
short test scenario simulated into a temporary folder."""

from __future__ import annotations

import tempfile
from pathlib import Path


def short_dataset(data: str | None) -> Path:
    if data:
        return Path(data)
    from pgnss_graph.sim.scenario import CONFIG_DIR, load_scenario
    from pgnss_graph.sim.simulate import simulate

    d = Path(tempfile.mkdtemp()) / "short"
    simulate(load_scenario(CONFIG_DIR / "short_test.yaml"), d)
    return d
