"""Perceived-environment NLOS (Wen et al.): LiDAR walls -> top edges -> NLOS detection/correction."""
