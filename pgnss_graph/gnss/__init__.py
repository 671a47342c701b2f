"""GNSS front end: RINEX in, satellite states, atmosphere, LS / WLS / DGNSS snapshot solutions out.

This sub-package imports only numpy (and pymap3d through ``pgnss_graph.frames``): ``pgnss spp``
must start fast, so nothing here may import GTSAM, Open3D or matplotlib.
"""
