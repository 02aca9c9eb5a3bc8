"""The runway frame used for trajectories, errors and profiles (docs/CONVENTIONS.md section 3, docs/ARCHITECTURE.md).

Horizontal coordinates are pyproj's azimuthal equidistant projection centred on the threshold (exact geodesic
distance and azimuth from it), rotated to the landing course: `along_m` down the landing direction (approaching
aircraft are negative), `cross_m` to its right. `up_m` is ellipsoidal height above the threshold, as approach
charts mean altitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pyproj import Geod, Transformer

from towerkit.descriptors.models import Airport, Runway

METRES_PER_NM = 1852.0
METRES_PER_FT = 0.3048
WGS84_GEOD = Geod(ellps="WGS84")


@dataclass(frozen=True)
class RunwayFrame:
    """Conversions between geodetic coordinates and one runway end's along/cross/up frame."""

    airport: Airport
    runway: Runway

    @classmethod
    def of(cls, airport: Airport, designator: str) -> "RunwayFrame":
        return cls(airport, airport.runway(designator))

    @property
    def threshold_lat_deg(self) -> float:
        return self.runway.threshold.lat_deg

    @property
    def threshold_lon_deg(self) -> float:
        return self.runway.threshold.lon_deg

    @property
    def threshold_h_ell_m(self) -> float:
        """Ellipsoidal height of the threshold (its MSL elevation plus the airport's geoid undulation)."""
        return self.airport.ellipsoidal_height_m(self.runway.threshold.elevation_m)

    @property
    def origin(self) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, h_ell_m) of the threshold: also the ENU origin of the runway."""
        return (self.threshold_lat_deg, self.threshold_lon_deg, self.threshold_h_ell_m)

    @property
    def touchdown_along_m(self) -> float:
        """Where the glide path meets the runway: TCH / tan(glide slope) past the threshold (~286 m for 15 m, 3 deg)."""
        ils = self.runway.ils
        return ils.tch_m / math.tan(math.radians(ils.glide_slope_deg))

    @cached_property
    def _aeqd(self) -> Transformer:
        return Transformer.from_crs(
            "EPSG:4326",
            f"+proj=aeqd +lat_0={self.threshold_lat_deg!r} +lon_0={self.threshold_lon_deg!r} +ellps=WGS84 +units=m",
            always_xy=True,
        )

    def geodetic_to_runway(
        self, lat_deg: np.ndarray | float, lon_deg: np.ndarray | float, h_ell_m: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Geodetic (deg, deg, ellipsoidal m) -> (along_m, cross_m, up_m)."""
        east, north = self._aeqd.transform(np.asarray(lon_deg, float), np.asarray(lat_deg, float))
        course = math.radians(self.runway.course_deg)
        east, north = np.asarray(east), np.asarray(north)
        along = east * math.sin(course) + north * math.cos(course)
        cross = east * math.cos(course) - north * math.sin(course)
        return along, cross, np.asarray(h_ell_m, float) - self.threshold_h_ell_m

    def runway_to_geodetic(
        self, along_m: np.ndarray | float, cross_m: np.ndarray | float, up_m: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(along_m, cross_m, up_m) -> geodetic (lat_deg, lon_deg, h_ell_m)."""
        course = math.radians(self.runway.course_deg)
        along, cross = np.asarray(along_m, float), np.asarray(cross_m, float)
        east = along * math.sin(course) + cross * math.cos(course)
        north = along * math.cos(course) - cross * math.sin(course)
        lon, lat = self._aeqd.transform(east, north, direction="INVERSE")
        return np.asarray(lat), np.asarray(lon), np.asarray(up_m, float) + self.threshold_h_ell_m

    def distance_to_touchdown_nm(self, along_m: np.ndarray | float) -> np.ndarray:
        """Horizontal distance from the along-track position to the touchdown point, in NM."""
        return np.abs(self.touchdown_along_m - np.asarray(along_m, float)) / METRES_PER_NM

    def along_for_touchdown_distance_m(self, dtt_nm: np.ndarray | float) -> np.ndarray:
        """Along-track position (m, negative: on the approach) that is `dtt_nm` before touchdown."""
        return self.touchdown_along_m - np.asarray(dtt_nm, float) * METRES_PER_NM

    def glide_path_up_m(self, along_m: np.ndarray | float) -> np.ndarray:
        """Height above the threshold of the nominal glide path at an along-track position (TCH at the threshold)."""
        ils = self.runway.ils
        return ils.tch_m - np.asarray(along_m, float) * math.tan(math.radians(ils.glide_slope_deg))


def geodesic_inverse(
    lat1_deg: np.ndarray | float, lon1_deg: np.ndarray | float, lat2_deg: np.ndarray | float, lon2_deg: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Forward azimuth (deg) and geodesic distance (m) from point 1 to point 2 on WGS84 (pyproj.Geod)."""
    azimuth, _, distance = WGS84_GEOD.inv(
        np.asarray(lon1_deg, float), np.asarray(lat1_deg, float), np.asarray(lon2_deg, float), np.asarray(lat2_deg, float)
    )
    return np.asarray(azimuth), np.asarray(distance)
