"""Faults injected into a data set's event stream, as the world or a sensor would make them.

Each function takes the replayed events (``LoadedDataset.events`` / ``recorded_events``) and
returns them with one fault: a GNSS outage, a false pseudorange on one satellite, a receiver
clock jump, a LiDAR dropout. The GNSS faults edit copies of the epochs (the originals stay
intact); a clock jump moves every pseudorange (and single difference) by c dt and the
snapshot clocks by dt, which is what the receiver's own snapshot would report.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pgnss_graph.gnss.constants import C_M_S
from pgnss_graph.navigation.events import GnssEvent, LidarEvent


def gnss_outage(events, t0_s: float, t1_s: float) -> list:
    """No GNSS epoch in [t0, t1) (a tunnel, an underpass, a receiver reset)."""
    return [e for e in events if not (isinstance(e, GnssEvent) and t0_s <= e.t_s < t1_s)]


def lidar_dropout(events, t0_s: float, t1_s: float) -> list:
    """No LiDAR frame in [t0, t1) (a driver crash, a disconnected cable)."""
    return [e for e in events if not (isinstance(e, LidarEvent) and t0_s <= e.t_s < t1_s)]


def _edit(ev: GnssEvent, **arrays) -> GnssEvent:
    return GnssEvent(ev.t_s, dataclasses.replace(ev.epoch, **arrays))


def false_pseudorange(events, sat: str, t0_s: float, t1_s: float, bias_m: float) -> list:
    """``bias_m`` added to ``sat``'s pseudorange (and single difference) in [t0, t1): a
    satellite fault or a reflection no model knows."""
    out = []
    for e in events:
        if isinstance(e, GnssEvent) and t0_s <= e.t_s < t1_s and sat in e.epoch.sat:
            m = (e.epoch.sat == sat).astype(float) * bias_m
            sd = None if e.epoch.sd_m is None else e.epoch.sd_m + m
            e = _edit(e, pr_m=e.epoch.pr_m + m, sd_m=sd)
        out.append(e)
    return out


def clock_jump(events, t_s: float, jump_s: float) -> list:
    """The receiver clock steps by ``jump_s`` at ``t_s`` (a millisecond jump of a steered clock)."""
    out = []
    for e in events:
        if isinstance(e, GnssEvent) and e.t_s >= t_s:
            ep = e.epoch
            sd = None if ep.sd_m is None else ep.sd_m + C_M_S * jump_s
            e = _edit(e, pr_m=ep.pr_m + C_M_S * jump_s, sd_m=sd,
                      spp_clock_s={s: c + jump_s for s, c in ep.spp_clock_s.items()})
        out.append(e)
    return out


def highest_satellite(events, t_s: float) -> str:
    """The satellite at the highest elevation in the first epoch at or after ``t_s``."""
    ep = next(e.epoch for e in events if isinstance(e, GnssEvent) and e.t_s >= t_s and e.epoch.n)
    return str(ep.sat[int(np.argmax(ep.el_rad))])


def drop_constellation(events, system: str, t0_s: float, t1_s: float) -> list:
    """Every ``system`` measurement gone in [t0, t1) (a constellation blocked by a street)."""
    out = []
    for e in events:
        if isinstance(e, GnssEvent) and t0_s <= e.t_s < t1_s:
            keep = e.epoch.system != system
            ep = e.epoch
            arrays = {k: getattr(ep, k)[keep] for k in ("sat", "system", "pr_m", "pr_sigma_m", "sat_pos_ecef_m",
                                                       "sat_vel_ecef_m_s", "sat_clk_s", "sat_clk_drift_s_s",
                                                       "rate_m_s", "rate_sigma_m_s", "wavelength_m", "el_rad",
                                                       "az_rad", "cn0_dbhz", "correction_m", "rec_index")}
            for k in ("sd_m", "sd_sigma_m"):
                if getattr(ep, k) is not None:
                    arrays[k] = getattr(ep, k)[keep]
            e = _edit(e, **arrays)
        out.append(e)
    return out
