"""RINEX 2.10/2.11 and 3.02-3.05 readers (observation and navigation).

Why hand-written: RTKLIB's reader (through ``pyrtklib``) is fast but reports nothing about bad
lines (it skips them silently) and returns one Python object per observation, which costs more to
turn into arrays than parsing does. These readers produce numpy arrays directly, name the file and
line of every problem, and read the 1,760-epoch TST file in about 0.15 s (``benchmarks/``).
"""

from .nav import NavData, read_nav, read_navs
from .obs import ObsHeader, Observations, read_obs

__all__ = ["NavData", "ObsHeader", "Observations", "read_nav", "read_navs", "read_obs"]
