"""Aircraft types: real dimensions, approach speed and attitude, and the 3-D shape the cameras see (docs/CONVENTIONS.md section 5).

Sources, per field:
- span, length, fuselage width and height, wing area and quarter-chord sweep, engine count: OpenAP's aircraft
  properties (`openap.prop.aircraft`), which ship offline with the openap package.
- approach speed: OpenAP's WRAP kinematic model (`openap.WRAP(code).finalapp_vcas()`: the default final-approach
  calibrated airspeed fitted to ADS-B data, and its minimum / maximum, the range the simulator draws from). A
  sea-level airport is assumed: TAS ~ CAS (the trajectory adds the wind to get ground speed).
- overall height (wheels to fin top; OpenAP has no such field): the manufacturers' published type dimensions
  (Boeing and Airbus airport-planning figures), in `_SUPPLEMENTS` below.
- approach angle of attack and fuselage belly clearance: ASSUMED typical values (pitch on a 3 deg glide path is
  about +2 to +3.5 deg, so the angle of attack is about 5 to 6.5 deg); they shape pitch and gear height only.

The bounding-box shape is the set of all mesh vertices (boxes use their convex-hull subset, which gives the same box);
`key_points_body()` names landmarks on that mesh. OpenAP imports pandas and takes ~1 s, so it loads on first use.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.errors import DataError
from towerkit.camera.attitude import body_to_enu_rotation, enu_to_enu_rotations
from towerkit.sim.flight.mesh import PART_NAMES, Airframe, Mesh, build_mesh, convex_hull_indices

KNOTS_PER_MPS = 3600.0 / 1852.0

# code: (overall height m [manufacturer], approach angle of attack deg [assumed], belly clearance m [assumed])
_SUPPLEMENTS: dict[str, tuple[float, float, float]] = {
    "B738": (12.55, 5.5, 1.4),
    "A320": (11.76, 5.5, 1.8),
    "A321": (11.76, 5.5, 1.8),
    "B789": (17.02, 5.0, 2.6),
    "B77W": (18.5, 5.0, 2.9),
    "A359": (17.05, 5.5, 2.6),
    "B744": (19.4, 5.5, 2.9),
    "A388": (24.1, 6.0, 3.0),
    "A333": (16.79, 5.0, 2.4),
    "E190": (10.57, 5.5, 1.2),
}

Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


class AircraftType(BaseModel):
    """One aircraft type: dimensions (m), approach speed (kt) and approach angle of attack (deg)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    code: Annotated[str, Field(min_length=2, max_length=4)]
    name: str
    span_m: Positive
    length_m: Positive
    height_m: Positive = Field(description="overall height, wheels to fin top")
    fuselage_width_m: Positive
    fuselage_height_m: Positive
    wing_area_m2: Positive
    wing_sweep_deg: Annotated[float, Field(ge=0.0, lt=60.0)]
    n_engines: Annotated[int, Field(ge=2, le=4)]
    approach_speed_kt: Annotated[float, Field(gt=60.0, lt=250.0)]
    approach_speed_min_kt: Annotated[float, Field(gt=60.0, lt=250.0)]
    approach_speed_max_kt: Annotated[float, Field(gt=60.0, lt=250.0)]
    angle_of_attack_deg: Annotated[float, Field(ge=0.0, le=15.0)]
    belly_clearance_m: Positive

    @property
    def approach_speed_mps(self) -> float:
        return self.approach_speed_kt / KNOTS_PER_MPS

    def airframe(self) -> Airframe:
        return Airframe(
            self.span_m, self.length_m, self.height_m, self.fuselage_width_m, self.fuselage_height_m,
            self.wing_area_m2, self.wing_sweep_deg, self.n_engines, self.belly_clearance_m,
        )

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertices (V, 3) float64 in body axes, metres; faces (F, 3) int32), read-only and shared: copy to modify.

        Faces are outward-oriented (counter-clockwise seen from outside in the right-handed body frame).
        """
        mesh = _mesh(self)
        return mesh.vertices, mesh.faces

    def mesh_face_parts(self) -> np.ndarray:
        """Part code of each face (F,) int8: an index into `PART_NAMES` (fuselage, wing, ..., gear), for shading."""
        return _mesh(self).face_parts

    def key_points_body(self) -> dict[str, np.ndarray]:
        """Named landmarks (body axes, m), each a mesh vertex: nose, tail_cone, left/right_wing_tip, fin_top,
        engine_1..n (inlet centres, left to right), fuselage_top, fuselage_bottom (at the origin's station)."""
        return dict(_mesh(self).key_points)

    def box_points_body(self) -> np.ndarray:
        """The points whose projections bound the box: the mesh vertices on its convex hull (K, 3), read-only.

        Same box as all vertices (the tests hold it), at a fraction of the projection cost.
        """
        return _box_points(self)


@lru_cache(maxsize=32)
def _mesh(aircraft: AircraftType) -> Mesh:
    return build_mesh(aircraft.airframe())


@lru_cache(maxsize=32)
def _box_points(aircraft: AircraftType) -> np.ndarray:
    vertices = _mesh(aircraft).vertices
    points = vertices[convex_hull_indices(vertices)].copy()
    points.setflags(write=False)
    return points


def known_aircraft_codes() -> tuple[str, ...]:
    """Type codes with the data this module needs (OpenAP dimensions plus the supplements)."""
    return tuple(sorted(_SUPPLEMENTS))


@lru_cache(maxsize=32)
def aircraft_type(code: str) -> AircraftType:
    """The AircraftType for an ICAO type designator (case-insensitive), e.g. "B738"; DataError if unknown."""
    key = str(code).strip().upper()
    if key not in _SUPPLEMENTS:
        raise DataError(f"unknown aircraft type {code!r} (known: {', '.join(known_aircraft_codes())})")
    from openap import WRAP, prop

    data = prop.aircraft(key)
    height_m, aoa_deg, clearance_m = _SUPPLEMENTS[key]
    wing, fuselage = data["wing"], data["fuselage"]
    approach = WRAP(key).finalapp_vcas()
    return AircraftType(
        code=key,
        name=str(data["aircraft"]),
        span_m=float(wing["span"]),
        length_m=float(fuselage["length"]),
        height_m=height_m,
        fuselage_width_m=float(fuselage["width"]),
        fuselage_height_m=float(fuselage["height"]),
        wing_area_m2=float(wing["area"]),
        wing_sweep_deg=float(wing["sweep"]),
        n_engines=int(data["engine"]["number"]),
        approach_speed_kt=float(approach["default"]) * KNOTS_PER_MPS,
        approach_speed_min_kt=float(approach["minimum"]) * KNOTS_PER_MPS,
        approach_speed_max_kt=float(approach["maximum"]) * KNOTS_PER_MPS,
        angle_of_attack_deg=aoa_deg,
        belly_clearance_m=clearance_m,
    )


__all__ = [
    "PART_NAMES", "AircraftType", "aircraft_type", "body_to_enu_rotation", "enu_to_enu_rotations", "known_aircraft_codes",
]
