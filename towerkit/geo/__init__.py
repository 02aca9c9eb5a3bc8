"""Geodesy through pyproj: geodetic <-> ECEF <-> ENU, and the runway frame of docs/CONVENTIONS.md section 3."""

from towerkit.geo.frames import (
    ecef_to_enu,
    ecef_to_enu_rotation,
    ecef_to_geodetic,
    enu_to_ecef,
    enu_to_enu_rotation,
    enu_to_geodetic,
    geodetic_to_ecef,
    geodetic_to_enu,
)
from towerkit.geo.runway import METRES_PER_FT, METRES_PER_NM, RunwayFrame, geodesic_inverse

__all__ = [
    "METRES_PER_FT", "METRES_PER_NM", "RunwayFrame", "ecef_to_enu", "ecef_to_enu_rotation", "ecef_to_geodetic",
    "enu_to_ecef", "enu_to_enu_rotation", "enu_to_geodetic", "geodesic_inverse", "geodetic_to_ecef", "geodetic_to_enu",
]
