#!/usr/bin/env bash
# README command 1: create .venv in the repository root, install pgnss_graph with everything it
# needs (Open3D's libusb comes from the libusb-package wheel, no system package), run the main job.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-python3.11}"
if ! command -v "$PY" >/dev/null 2>&1; then
    echo "error: $PY not found (set PYTHON=/path/to/python3.11)" >&2
    exit 1
fi
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e ".[test]"
.venv/bin/python -c "from pgnss_graph.open3d_loader import open3d; open3d()" \
    || { echo "error: Open3D does not import in .venv" >&2; exit 1; }

# Main job: every estimator on the built-in urban-canyon scenario (simulated once, then cached
# in ~/.cache/pgnss_graph), evaluated against its truth; the run folder is results/urban_canyon.
.venv/bin/pgnss run --out results/urban_canyon
