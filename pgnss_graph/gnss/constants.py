"""Physical and system constants (IS-GPS-200, Galileo OS SIS ICD, BeiDou ICD B1I)."""

from __future__ import annotations

C_M_S = 299_792_458.0  # speed of light
OMEGA_E_GPS_RAD_S = 7.2921151467e-5  # WGS-84 Earth rotation rate (also Galileo)
OMEGA_E_BDS_RAD_S = 7.2921150e-5  # CGCS2000 Earth rotation rate
MU_GPS_M3_S2 = 3.9860050e14  # IS-GPS-200 gravitational parameter
MU_GAL_M3_S2 = 3.986004418e14
MU_BDS_M3_S2 = 3.986004418e14

SECONDS_PER_WEEK = 604_800.0
BDT_MINUS_GPST_S = -14.0  # BDT = GPST - 14 s
BDT_WEEK_OFFSET = 1356  # BDT week 0 starts at GPS week 1356

# Carrier frequencies, Hz
FREQ_HZ = {
    ("G", "1"): 1575.42e6, ("G", "2"): 1227.60e6, ("G", "5"): 1176.45e6,
    ("E", "1"): 1575.42e6, ("E", "5"): 1176.45e6, ("E", "7"): 1207.14e6, ("E", "8"): 1191.795e6,
    ("E", "6"): 1278.75e6,
    ("C", "2"): 1561.098e6, ("C", "1"): 1575.42e6, ("C", "7"): 1207.14e6, ("C", "6"): 1268.52e6,
    ("C", "5"): 1176.45e6, ("C", "8"): 1191.795e6,
    ("J", "1"): 1575.42e6, ("J", "2"): 1227.60e6, ("J", "5"): 1176.45e6,
}
F_L1_HZ = 1575.42e6

# Systems whose broadcast orbits are Keplerian and handled here. GLONASS (state vectors) is
# read but not used for positioning yet.
KEPLER_SYSTEMS = ("G", "E", "C", "J")
SYSTEM_NAMES = {"G": "GPS", "R": "GLONASS", "E": "Galileo", "C": "BeiDou", "J": "QZSS",
                "S": "SBAS", "I": "NavIC"}

# Maximum |t - toe| for an ephemeris to be used, seconds (RTKLIB's MAXDTOE* values; Galileo as
# in RTKLIB demo5, whose 4 h matches the Galileo ephemeris validity).
MAX_EPH_AGE_S = {"G": 7200.0, "J": 7200.0, "E": 14400.0, "C": 21600.0}


def is_beidou_geo(prn: int) -> bool:
    """BeiDou GEO satellites (C01-C05, C59-C63) use the special GEO orbit formulas."""
    return prn <= 5 or prn >= 59
