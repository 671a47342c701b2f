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
.venv/bin/python -c "from pgnss_graph._open3d import open3d; open3d()" \
    || { echo "error: Open3D does not import in .venv" >&2; exit 1; }

# Main job. Until `pgnss run` exists it is the single-point solution of the real Hong Kong
# urban-canyon sample (GPS + BeiDou), evaluated against its ground truth.
DATA=../shared/data/hk-tst-20190428
if [ -d "$DATA" ]; then
    mkdir -p results
    .venv/bin/pgnss spp "$DATA/COM3_190428_124409.obs" "$DATA/hksc1180.19n" "$DATA/hksc1180.19b" \
        --systems G,C --out results/hk_tst_wls.csv --pos results/hk_tst_wls.pos \
        --truth "$DATA/groundTruth_TST.csv"
else
    echo "sample data $DATA not found: installed, main job skipped"
fi
