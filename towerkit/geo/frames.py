"""Geodetic (WGS84, EPSG:4979), ECEF (EPSG:4978) and local ENU frames, all through pyproj.

Every function is vectorised over numpy arrays (scalars work too) and uses ellipsoidal heights in metres.
No flat-earth shortcut: at 10 NM the curvature drop is ~27 m, which a camera sees.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from pyproj import Transformer

ArrayLike = np.ndarray | float


@lru_cache(maxsize=1)
def _geodetic_ecef() -> Transformer:
    return Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)


@lru_cache(maxsize=64)
def _topocentric(lat0_deg: float, lon0_deg: float, h0_m: float) -> Transformer:
    """ECEF -> ENU at an origin (pyproj's topocentric conversion); inverse gives ENU -> ECEF."""
    return Transformer.from_pipeline(
        f"+proj=topocentric +ellps=WGS84 +lat_0={lat0_deg!r} +lon_0={lon0_deg!r} +h_0={h0_m!r}"
    )


def _arrays(*values: ArrayLike) -> list[np.ndarray]:
    return [np.asarray(v, dtype=np.float64) for v in values]


def geodetic_to_ecef(lat_deg: ArrayLike, lon_deg: ArrayLike, h_m: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """WGS84 latitude/longitude (deg) and ellipsoidal height (m) -> ECEF x, y, z (m)."""
    lat, lon, h = _arrays(lat_deg, lon_deg, h_m)
    x, y, z = _geodetic_ecef().transform(lon, lat, h)
    return np.asarray(x), np.asarray(y), np.asarray(z)


def ecef_to_geodetic(x_m: ArrayLike, y_m: ArrayLike, z_m: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ECEF x, y, z (m) -> latitude, longitude (deg), ellipsoidal height (m)."""
    x, y, z = _arrays(x_m, y_m, z_m)
    lon, lat, h = _geodetic_ecef().transform(x, y, z, direction="INVERSE")
    return np.asarray(lat), np.asarray(lon), np.asarray(h)


def ecef_to_enu(
    x_m: ArrayLike, y_m: ArrayLike, z_m: ArrayLike, origin: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ECEF -> east, north, up (m) at origin = (lat_deg, lon_deg, h_ell_m)."""
    x, y, z = _arrays(x_m, y_m, z_m)
    e, n, u = _topocentric(*map(float, origin)).transform(x, y, z)
    return np.asarray(e), np.asarray(n), np.asarray(u)


def enu_to_ecef(
    e_m: ArrayLike, n_m: ArrayLike, u_m: ArrayLike, origin: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """East, north, up (m) at origin = (lat_deg, lon_deg, h_ell_m) -> ECEF (m)."""
    e, n, u = _arrays(e_m, n_m, u_m)
    x, y, z = _topocentric(*map(float, origin)).transform(e, n, u, direction="INVERSE")
    return np.asarray(x), np.asarray(y), np.asarray(z)


def geodetic_to_enu(
    lat_deg: ArrayLike, lon_deg: ArrayLike, h_m: ArrayLike, origin: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geodetic (deg, deg, ellipsoidal m) -> ENU (m) at origin = (lat_deg, lon_deg, h_ell_m)."""
    return ecef_to_enu(*geodetic_to_ecef(lat_deg, lon_deg, h_m), origin)


def enu_to_geodetic(
    e_m: ArrayLike, n_m: ArrayLike, u_m: ArrayLike, origin: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ENU (m) at origin -> geodetic (deg, deg, ellipsoidal m)."""
    return ecef_to_geodetic(*enu_to_ecef(e_m, n_m, u_m, origin))


def ecef_to_enu_rotation(lat_deg: float, lon_deg: float) -> np.ndarray:
    """3x3 rotation taking ECEF direction vectors to ENU at (lat, lon); rows are e, n, u in ECEF.

    Used for directions (attitude, rays), where a point transform would add the origin offset.
    """
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])


def enu_to_enu_rotation(source: tuple[float, float, float], target: tuple[float, float, float]) -> np.ndarray:
    """Rotation of direction vectors from the ENU frame at `source` to the ENU frame at `target`."""
    return ecef_to_enu_rotation(target[0], target[1]) @ ecef_to_enu_rotation(source[0], source[1]).T
