"""Detect the building walls of a real Hong Kong street scan and draw its skyplot.

Reads ``../shared/data/urbannav-hk-lidar-frame/2.pcd`` (an HDL-32E sweep from UrbanNav), finds
the walls with the perception front end, extends their top edges to a default height (no city
model comes with this scan) and writes ``results/urbannav_scan_skyplot.png`` plus a bird's-eye
view of the detected walls, ``results/urbannav_scan_walls.png``.

Usage:  .venv/bin/python examples/urbannav_scan_skyplot.py [PCD] [--height 40]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pgnss_graph.open3d_loader import open3d
from pgnss_graph.evaluation.plots import pyplot, skyplot
from pgnss_graph.perception.frontend import detect_walls
from pgnss_graph.perception.skyplot import SkyView
from pgnss_graph.perception.segmentation import SegmentationConfig
from pgnss_graph.perception.skyplot import top_edges
from pgnss_graph.perception.surfaces import SurfaceConfig, as_walls

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("pcd", nargs="?",
                    default=str(ROOT / ".." / "shared" / "data" / "urbannav-hk-lidar-frame" / "2.pcd"))
    ap.add_argument("--height", type=float, default=40.0, help="building height for the top edges (m)")
    ap.add_argument("--out", default=str(ROOT / "results"))
    a = ap.parse_args()
    pts = open3d().t.io.read_point_cloud(a.pcd).point.positions.numpy()
    fw = detect_walls(pts, SegmentationConfig(), SurfaceConfig())
    print(f"{a.pcd}: {fw.n_points} points, {fw.n_clusters} clusters, {len(fw.walls)} walls {fw.reason}")
    for w in fw.walls:
        mid = 0.5 * (w.p0 + w.p1)
        print(f"  wall at ({mid[0]:6.1f}, {mid[1]:6.1f}) m, {w.length_m:5.1f} m long, normal "
              f"({w.normal[0]:+.2f}, {w.normal[1]:+.2f}), seen {w.z0:.1f}..{w.z1:.1f} m")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    walls = as_walls(fw.walls, a.height)
    # The sensor frame is used as a local level frame (x east, y north is assumed for the plot).
    edges = top_edges(walls, np.array([0.0, 0.0, 0.0]))
    view = SkyView(edges, np.zeros(0, "<U3"), np.zeros(0), np.zeros(0), np.zeros(0, "<U12"))
    p = skyplot(view, out / "urbannav_scan_skyplot.png",
                f"UrbanNav HK scan: top edges at {a.height:.0f} m (sensor frame)")
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 7))
    m = np.linalg.norm(pts[:, :2], axis=1) < 60
    ax.scatter(pts[m, 0], pts[m, 1], s=0.2, c="#999999")
    for w in fw.walls:
        ax.plot([w.p0[0], w.p1[0]], [w.p0[1], w.p1[1]], "r-", lw=2)
        mid = 0.5 * (w.p0 + w.p1)
        ax.arrow(mid[0], mid[1], 2 * w.normal[0], 2 * w.normal[1], head_width=0.8, color="r")
    ax.set_aspect("equal")
    ax.set_title("Detected walls (red, normals towards the sensor)")
    fig.savefig(out / "urbannav_scan_walls.png", dpi=100)
    print(f"wrote {p} and {out / 'urbannav_scan_walls.png'}")


if __name__ == "__main__":
    main()
