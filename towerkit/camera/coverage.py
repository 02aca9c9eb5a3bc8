"""What a camera sees of its runway's nominal approach: pixel position and apparent aircraft width by distance.

The nominal approach is the glide path, capped by the level segment of the runway's highest `at` fix (the same
profile shape the simulator flies, without the randomisation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from towerkit.camera.model import CameraModel
from towerkit.geo.runway import METRES_PER_FT, RunwayFrame


@dataclass(frozen=True)
class CoverageRow:
    dtt_nm: float
    along_m: float
    up_m: float
    range_m: float
    x_px: float
    y_px: float
    width_px: float
    in_view: bool


def nominal_up_m(frame: RunwayFrame, along_m: np.ndarray) -> np.ndarray:
    """Height above threshold of the nominal profile: the glide path, no higher than the level 'at' fix altitude."""
    up = frame.glide_path_up_m(along_m)
    levels = [fix.altitude_ft * METRES_PER_FT - frame.runway.threshold.elevation_m for fix in frame.runway.approach if fix.kind == "at"]
    if levels:
        up = np.minimum(up, max(levels))
    return np.maximum(up, 0.0)


def approach_coverage(
    camera: CameraModel, frame: RunwayFrame, distances_nm: np.ndarray, span_m: float
) -> list[CoverageRow]:
    """Project the nominal approach (centre and both wing tips, wings level across the course) at each distance."""
    distances = np.asarray(distances_nm, dtype=float)
    along = frame.along_for_touchdown_distance_m(distances)
    up = nominal_up_m(frame, along)
    rows = []
    for cross in (0.0, -span_m / 2.0, span_m / 2.0):
        lat, lon, h = frame.runway_to_geodetic(along, np.full_like(along, cross), up)
        rows.append(camera.geodetic_to_pixel(lat, lon, h))
    (u, v, z), (ul, vl, _), (ur, vr, _) = rows
    width = np.hypot(ur - ul, vr - vl)
    visible = camera.is_visible(u, v, z)
    return [
        CoverageRow(float(d), float(a), float(hh), float(zz), float(uu), float(vv), float(w), bool(ok))
        for d, a, hh, zz, uu, vv, w, ok in zip(distances, along, up, z, u, v, width, visible)
    ]
