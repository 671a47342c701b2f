"""pgnss_graph: perception-aided GNSS positioning in urban canyons.

Layout (one concept per sub-package):

- ``gnss/``        RINEX reading, broadcast ephemerides, atmosphere, snapshot solvers (LS/WLS/DGNSS)
- ``evaluation/``  ground-truth readers, error metrics
- ``frames``       the one module that owns frame conversions (ECEF, geodetic, ENU)
- ``cli``          the ``pgnss`` command line, a thin layer over library functions
"""

__version__ = "0.1.0"
