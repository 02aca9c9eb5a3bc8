"""Surveillance altitudes -> ellipsoidal heights (docs/DATASET.md "Recorded data", docs/CONVENTIONS.md section 2).

Why: ADS-B and Mode S report *pressure altitude* (feet on the 1013.25 hPa standard setting), not a height. Over a
10 NM approach towerkit's errors are metres, and a 10 hPa wrong setting is about 83 m of height, so the conversion
uses the ISA troposphere exactly instead of a "27 ft per hPa" rule:

    p(H_p)    = p0 * (1 - L * H_p / T0) ** n          pressure at pressure altitude H_p (p0 = 1013.25 hPa)
    H(p, QNH) = T0 / L * (1 - (p / QNH) ** (1 / n))   what an altimeter set to QNH reads: altitude above MSL

with T0 = 288.15 K, L = 0.0065 K/m, n = g0 M / (R L) = 5.2558. Combined:
    H = T0 / L - (T0 / L - H_p) * (p0 / QNH) ** (1 / n).
This is the altimeter's ISA altitude: it is the true height above MSL only in an ISA temperature column (a column
10 K warmer than ISA puts the aircraft about 4 % of its height above the station higher than indicated); geometric
(GNSS) altitude has no such error and is preferred when the recording has it. MSL -> ellipsoidal height uses the
airport's constant geoid undulation N (h = H + N), as everywhere in towerkit.
"""

from __future__ import annotations

import numpy as np

from towerkit.geo import METRES_PER_FT

STANDARD_PRESSURE_HPA = 1013.25
ISA_T0_K = 288.15
ISA_LAPSE_K_PER_M = 0.0065
#: g0 * M / (R * L) with g0 = 9.80665 m/s^2, M = 0.0289644 kg/mol, R = 8.3144598 J/(mol K): the ISA exponent.
ISA_EXPONENT = 9.80665 * 0.0289644 / (8.3144598 * ISA_LAPSE_K_PER_M)
_SCALE_M = ISA_T0_K / ISA_LAPSE_K_PER_M  # 44330.8 m: where the ISA troposphere formula reaches zero pressure


def pressure_at_altitude_hpa(pressure_altitude_m: np.ndarray | float) -> np.ndarray:
    """ISA static pressure (hPa) at a pressure altitude (m)."""
    h = np.asarray(pressure_altitude_m, np.float64)
    return STANDARD_PRESSURE_HPA * (1.0 - h / _SCALE_M) ** ISA_EXPONENT


def pressure_altitude_to_msl_m(pressure_altitude_ft: np.ndarray | float, qnh_hpa: float) -> np.ndarray:
    """Altitude above MSL (m) that an altimeter set to `qnh_hpa` shows at this pressure altitude (ft, 1013.25 hPa)."""
    h_p = np.asarray(pressure_altitude_ft, np.float64) * METRES_PER_FT
    return _SCALE_M - (_SCALE_M - h_p) * (STANDARD_PRESSURE_HPA / float(qnh_hpa)) ** (1.0 / ISA_EXPONENT)


def msl_to_pressure_altitude_ft(altitude_msl_m: np.ndarray | float, qnh_hpa: float) -> np.ndarray:
    """The inverse: pressure altitude (ft) of an aircraft at `altitude_msl_m` (ISA column) when the QNH is
    `qnh_hpa` (what its transponder would report)."""
    h = np.asarray(altitude_msl_m, np.float64)
    h_p = _SCALE_M - (_SCALE_M - h) * (float(qnh_hpa) / STANDARD_PRESSURE_HPA) ** (1.0 / ISA_EXPONENT)
    return h_p / METRES_PER_FT


def geometric_to_ellipsoidal_m(altitude_geom_ft: np.ndarray | float, reference: str, geoid_undulation_m: float
                               ) -> np.ndarray:
    """GNSS altitude (ft) -> ellipsoidal height (m): `reference` 'ellipsoid' (HAE, ADS-B version 2's GNSS height,
    readsb's `alt_geom`) is used as is; 'msl' adds the geoid undulation."""
    h = np.asarray(altitude_geom_ft, np.float64) * METRES_PER_FT
    if reference == "ellipsoid":
        return h
    if reference == "msl":
        return h + float(geoid_undulation_m)
    raise ValueError(f"geometric reference must be 'ellipsoid' or 'msl' (got {reference!r})")
