"""Pydantic models of what an airport, a runway and a camera are (docs/CONVENTIONS.md sections 2-4).

Descriptors are validated once, at load, and are frozen afterwards: everything downstream trusts them.
Units are in the field names; degrees and metres (MSL) throughout, feet and NM only for published fixes.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

_DESIGNATOR = re.compile(r"^(0[1-9]|[12][0-9]|3[0-6])([LCR])?$")
_SLUG = re.compile(r"^[a-z0-9]+(-[a-z0-9]+)*$")
_ICAO = re.compile(r"^[A-Z]{4}$")
_OPPOSITE_SIDE = {"L": "R", "R": "L", "C": "C", "": ""}

Latitude = Annotated[float, Field(strict=True, ge=-90.0, le=90.0, allow_inf_nan=False)]
Longitude = Annotated[float, Field(strict=True, ge=-180.0, le=180.0, allow_inf_nan=False)]
Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]

#: Plausibility limits of a tower camera (fields of view, OpenCV distortion k1, k2, p1, p2, k3, distance from
#: its airport's nearest runway threshold).
MIN_FOV_DEG, MAX_FOV_DEG = 0.5, 170.0
DISTORTION_LIMITS = (2.0, 2.0, 0.1, 0.1, 5.0)
MAX_CAMERA_DISTANCE_M = 30_000.0


class Frozen(BaseModel):
    """Base of every descriptor model: immutable, unknown keys rejected (misspellings are errors)."""

    model_config = ConfigDict(frozen=True, extra="forbid")


class Threshold(Frozen):
    """Landing threshold on the runway centreline."""

    lat_deg: Latitude
    lon_deg: Longitude
    elevation_m: Annotated[float, Field(strict=True, ge=-500.0, le=6000.0)] = Field(description="metres MSL")


class Ils(Frozen):
    """Glide path geometry. Defaults are the ICAO standard values (3.0 deg, 15 m / 50 ft TCH)."""

    glide_slope_deg: Annotated[float, Field(strict=True, gt=1.5, le=7.0)] = 3.0
    tch_m: Annotated[float, Field(strict=True, gt=0.0, le=40.0)] = 15.0


class Fix(Frozen):
    """A published approach fix: distance from the threshold and the altitude to be at (or above) there."""

    name: Annotated[str, Field(min_length=1, max_length=16)]
    distance_nm: Annotated[float, Field(strict=True, gt=0.0, le=40.0)]
    altitude_ft: Annotated[float, Field(strict=True, ge=0.0, le=20000.0)] = Field(description="feet MSL")
    kind: Literal["at", "at_or_above"] = "at"


class Runway(Frozen):
    """One landing direction of a runway (each physical runway has two)."""

    designator: str
    threshold: Threshold
    course_deg: Annotated[float, Field(strict=True, ge=0.0, lt=360.0)] = Field(description="true course of the landing direction")
    length_m: Annotated[float, Field(strict=True, gt=0.0, le=6000.0)]
    width_m: Annotated[float, Field(strict=True, gt=0.0, le=150.0)]
    displaced_threshold_m: Annotated[float, Field(strict=True, ge=0.0, le=3000.0)] = 0.0
    ils: Ils = Ils()
    approach: tuple[Fix, ...] = ()

    @field_validator("designator")
    @classmethod
    def _designator_format(cls, value: str) -> str:
        if not _DESIGNATOR.match(value):
            raise ValueError("runway designator must be 01-36 with an optional L, C or R, e.g. '02L'")
        return value

    @field_validator("approach")
    @classmethod
    def _fixes_ordered(cls, fixes: tuple[Fix, ...]) -> tuple[Fix, ...]:
        distances = [fix.distance_nm for fix in fixes]
        if any(b <= a for a, b in zip(distances, distances[1:])):
            raise ValueError(f"approach fixes must be ordered by increasing distance_nm, got {distances}")
        return fixes

    @property
    def number(self) -> int:
        return int(self.designator[:2])

    @property
    def side(self) -> str:
        return self.designator[2:]

    @property
    def reciprocal_designator(self) -> str:
        number = (self.number + 18 - 1) % 36 + 1
        return f"{number:02d}{_OPPOSITE_SIDE[self.side]}"


class Airport(Frozen):
    """An airport: reference elevation, geoid undulation (h_ell = H_msl + N) and its runway ends."""

    icao: str
    name: Annotated[str, Field(min_length=1)]
    elevation_m: Annotated[float, Field(strict=True, ge=-500.0, le=6000.0)] = Field(description="metres MSL")
    geoid_undulation_m: Annotated[float, Field(strict=True, ge=-110.0, le=90.0)]
    runways: Annotated[tuple[Runway, ...], Field(min_length=1)]

    @field_validator("icao")
    @classmethod
    def _icao_format(cls, value: str) -> str:
        if not _ICAO.match(value):
            raise ValueError("ICAO code must be four capital letters, e.g. 'WSSS'")
        return value

    @model_validator(mode="after")
    def _runway_ends_consistent(self) -> "Airport":
        by_designator: dict[str, Runway] = {}
        for runway in self.runways:
            if runway.designator in by_designator:
                raise ValueError(f"runway {runway.designator} is listed twice")
            by_designator[runway.designator] = runway
        for runway in self.runways:
            other = by_designator.get(runway.reciprocal_designator)
            if other is not None and runway.designator < other.designator:
                _check_reciprocal(runway, other)
        return self

    def runway(self, designator: str) -> Runway:
        """The runway end with this designator; KeyError-like DescriptorError naming the available ones."""
        for runway in self.runways:
            if runway.designator == designator:
                return runway
        from towerkit.errors import DescriptorError

        available = ", ".join(r.designator for r in self.runways)
        raise DescriptorError(f"airport {self.icao} has no runway {designator!r} (available: {available})")

    def ellipsoidal_height_m(self, height_msl_m: float) -> float:
        """Ellipsoidal height of a height given in metres MSL at this airport."""
        return height_msl_m + self.geoid_undulation_m


def _check_reciprocal(a: Runway, b: Runway) -> None:
    """Both ends of one runway: opposite courses, each threshold down the other's course, within the length."""
    from pyproj import Geod

    course_gap = abs(((a.course_deg - b.course_deg) % 360.0) - 180.0)
    if course_gap > 2.0:
        raise ValueError(
            f"runways {a.designator}/{b.designator}: courses {a.course_deg} and {b.course_deg} are not reciprocal "
            f"(differ from 180 deg by {course_gap:.2f} deg; allowed 2)"
        )
    azimuth, _, distance = Geod(ellps="WGS84").inv(
        a.threshold.lon_deg, a.threshold.lat_deg, b.threshold.lon_deg, b.threshold.lat_deg
    )
    if distance > a.length_m + 1.0:
        raise ValueError(
            f"runways {a.designator}/{b.designator}: thresholds are {distance:.0f} m apart, more than the "
            f"length {a.length_m:.0f} m"
        )
    bearing_gap = abs(((azimuth - a.course_deg + 180.0) % 360.0) - 180.0)
    if distance > 100.0 and bearing_gap > 1.0:
        raise ValueError(
            f"runways {a.designator}/{b.designator}: threshold {b.designator} lies at azimuth {azimuth % 360:.2f} deg "
            f"from {a.designator}, not along its course {a.course_deg} deg (allowed 1 deg)"
        )


class Position(Frozen):
    """Camera position; height in metres MSL (the airport's geoid undulation makes it ellipsoidal)."""

    lat_deg: Latitude
    lon_deg: Longitude
    height_m: Annotated[float, Field(strict=True, ge=-500.0, le=9000.0)]


class Orientation(Frozen):
    """Optical axis: azimuth from true north clockwise, elevation above the local horizontal, roll about the axis."""

    azimuth_deg: Annotated[float, Field(strict=True, ge=0.0, lt=360.0)]
    elevation_deg: Annotated[float, Field(strict=True, ge=-90.0, le=90.0)]
    roll_deg: Annotated[float, Field(strict=True, ge=-180.0, le=180.0)] = 0.0


class Intrinsics(Frozen):
    """Pinhole intrinsics in pixels. Give fx/fy (and optionally cx/cy) or hfov_deg; the principal point defaults
    to the image centre ((w-1)/2, (h-1)/2, since pixel (0, 0) is the centre of the top-left pixel)."""

    width_px: Annotated[int, Field(strict=True, gt=0, le=20000)]
    height_px: Annotated[int, Field(strict=True, gt=0, le=20000)]
    fx_px: Annotated[float, Field(strict=True, gt=0.0, allow_inf_nan=False)]
    fy_px: Annotated[float, Field(strict=True, gt=0.0, allow_inf_nan=False)]
    cx_px: Finite
    cy_px: Finite

    @model_validator(mode="before")
    @classmethod
    def _resolve_hfov(cls, data: object) -> object:
        if not isinstance(data, dict):
            return data
        data = dict(data)
        hfov = data.pop("hfov_deg", None)
        if hfov is not None:
            if "fx_px" in data or "fy_px" in data:
                raise ValueError("give either hfov_deg or fx_px/fy_px, not both")
            if isinstance(hfov, bool) or not isinstance(hfov, (int, float)) or not 0.0 < float(hfov) < 179.0:
                raise ValueError(f"hfov_deg must be a number in (0, 179) (got {hfov!r})")
            width = data.get("width_px")
            # An invalid width is reported on its own field; a placeholder focal length avoids a cascade error.
            valid_width = isinstance(width, (int, float)) and not isinstance(width, bool) and width > 0
            focal = (float(width) / 2.0) / math.tan(math.radians(float(hfov)) / 2.0) if valid_width else 1.0
            data["fx_px"] = focal
            data["fy_px"] = focal
        for axis, size_key in (("cx_px", "width_px"), ("cy_px", "height_px")):
            size = data.get(size_key)
            if axis not in data:
                data[axis] = (float(size) - 1.0) / 2.0 if isinstance(size, (int, float)) and size > 0 else 0.0
        return data

    @model_validator(mode="after")
    def _principal_point_inside(self) -> "Intrinsics":
        if not (0.0 <= self.cx_px <= self.width_px - 1 and 0.0 <= self.cy_px <= self.height_px - 1):
            raise ValueError(
                f"principal point ({self.cx_px}, {self.cy_px}) must lie inside the "
                f"{self.width_px}x{self.height_px} image"
            )
        return self

    @model_validator(mode="after")
    def _plausible_focal_length(self) -> "Intrinsics":
        """A focal length is checked against the field of view it gives: a typo in fx_px (1e-300, a second key)
        must not pass as a fisheye or a telescope."""
        vfov = math.degrees(2.0 * math.atan((self.height_px / 2.0) / self.fy_px))
        if not (MIN_FOV_DEG <= self.hfov_deg <= MAX_FOV_DEG and MIN_FOV_DEG <= vfov <= MAX_FOV_DEG):
            raise ValueError(f"fx_px {self.fx_px:g} / fy_px {self.fy_px:g} give a {self.hfov_deg:.3g} x {vfov:.3g} deg field "
                             f"of view; a tower camera has {MIN_FOV_DEG:g}..{MAX_FOV_DEG:g} deg")
        if not 0.5 <= self.fx_px / self.fy_px <= 2.0:
            raise ValueError(f"fx_px / fy_px = {self.fx_px / self.fy_px:.3g}; pixels are at most 2:1 (typo in one of them?)")
        return self

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan((self.width_px / 2.0) / self.fx_px))


class Camera(Frozen):
    """A fixed tower camera watching one runway's approach."""

    id: str
    airport: str
    runway: str
    position: Position
    orientation: Orientation
    intrinsics: Intrinsics
    distortion: tuple[Finite, Finite, Finite, Finite, Finite] = (0.0, 0.0, 0.0, 0.0, 0.0)
    fps: Annotated[float, Field(strict=True, gt=0.0, le=240.0)] = 30.0

    @field_validator("distortion")
    @classmethod
    def _plausible_distortion(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        for name, coefficient, limit in zip(("k1", "k2", "p1", "p2", "k3"), value, DISTORTION_LIMITS):
            if abs(coefficient) > limit:
                raise ValueError(f"distortion {name} = {coefficient:g} is beyond +-{limit:g} (OpenCV order k1, k2, p1, "
                                 "p2, k3; a tower camera's lens distorts far less)")
        return value

    @field_validator("id")
    @classmethod
    def _id_is_slug(cls, value: str) -> str:
        if not _SLUG.match(value) or len(value) > 64:
            raise ValueError("camera id must be a lowercase slug (letters, digits, single dashes), e.g. 'wsss-cam1'")
        return value

    @field_validator("airport")
    @classmethod
    def _airport_icao(cls, value: str) -> str:
        if not _ICAO.match(value):
            raise ValueError("airport must be a four-letter ICAO code, e.g. 'WSSS'")
        return value

    @field_validator("runway")
    @classmethod
    def _runway_designator(cls, value: str) -> str:
        if not _DESIGNATOR.match(value):
            raise ValueError("runway designator must be 01-36 with an optional L, C or R, e.g. '02L'")
        return value
