"""Pointing a new camera at its runway's approach: the azimuth and elevation of the nominal glide path at a chosen
distance, and whether the camera then sees enough of the approach to be worth adding (`towerkit camera new`).

All geometry goes through towerkit.geo (pyproj) and the camera model of docs/CONVENTIONS.md section 4; nothing is
flat-earth, so a far aim point comes out a little below the camera's horizontal plane as it should.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from towerkit.camera.coverage import CoverageRow, nominal_up_m
from towerkit.descriptors.models import Airport, Position
from towerkit.geo.frames import geodetic_to_enu
from towerkit.geo.runway import RunwayFrame

#: Distances of the coverage table (NM to touchdown) that `camera coverage` and `camera new` print.
COVERAGE_DISTANCES_NM = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0)
#: Reference aircraft wing span: B737-800 (OpenAP aircraft properties), the paper's type.
B738_SPAN_M = 34.32
#: Below this distance from the aim point a camera would stand on the approach itself (no useful view of it).
_MIN_AIM_RANGE_M = 100.0


@dataclass(frozen=True)
class Aim:
    """Where the optical axis points: the nominal approach `dtt_nm` before touchdown, seen from the camera."""

    azimuth_deg: float
    elevation_deg: float
    range_m: float
    dtt_nm: float


def aim_at_approach(position: Position, airport: Airport, runway: str, dtt_nm: float) -> Aim:
    """Azimuth (true, clockwise) and elevation (above the camera's horizontal plane) of the nominal approach point
    `dtt_nm` before touchdown, from a camera at `position` (metres MSL)."""
    frame = RunwayFrame.of(airport, runway)
    along = frame.along_for_touchdown_distance_m(np.array([dtt_nm], float))
    lat, lon, h = frame.runway_to_geodetic(along, np.zeros(1), nominal_up_m(frame, along))
    origin = (position.lat_deg, position.lon_deg, airport.ellipsoidal_height_m(position.height_m))
    east, north, up = (float(np.asarray(v).reshape(-1)[0]) for v in geodetic_to_enu(lat, lon, h, origin))
    horizontal = math.hypot(east, north)
    return Aim(
        azimuth_deg=math.degrees(math.atan2(east, north)) % 360.0,
        elevation_deg=math.degrees(math.atan2(up, horizontal)),
        range_m=math.hypot(horizontal, up),
        dtt_nm=float(dtt_nm),
    )


def coverage_problem(aim: Aim, rows: list[CoverageRow], min_width_px: float) -> str | None:
    """Why a camera aimed so cannot serve its approach (None when it can): it stands on the approach, or the
    reference aircraft is narrower than the detector floor `min_width_px` at the aim point, or no table distance
    has the aircraft in view and wide enough."""
    if aim.range_m < _MIN_AIM_RANGE_M:
        return f"the camera is {aim.range_m:.0f} m from the approach point it aims at (needs >= {_MIN_AIM_RANGE_M:.0f} m)"
    usable = [r for r in rows if r.in_view and r.width_px >= min_width_px]
    at_aim = [r for r in rows if abs(r.dtt_nm - aim.dtt_nm) < 1e-9]
    if at_aim and at_aim[0].width_px < min_width_px:
        return (f"at the aim point ({aim.dtt_nm:g} NM) the reference aircraft is {at_aim[0].width_px:.1f} px wide, below "
                f"the detector floor of {min_width_px:g} px: use a narrower --hfov, a larger --fx or a nearer --aim-nm")
    if not usable:
        return (f"the approach is in view and at least {min_width_px:g} px wide at none of "
                f"{', '.join(f'{r.dtt_nm:g}' for r in rows)} NM")
    return None
