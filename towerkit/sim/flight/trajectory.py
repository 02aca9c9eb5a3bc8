"""Final-approach trajectories for any runway end of any airport descriptor, sampled at the cameras' frame rate.

The flight is integrated in the runway frame (along/cross/up, docs/ARCHITECTURE.md) and converted once with
`RunwayFrame.runway_to_geodetic`. It starts `start_dtt_nm` from touchdown and ends at the last sample before the
threshold (along = 0). Each approach is one of two families (`family`; "mixed" draws one per approach), flown as
real traffic flies them (docs/DATASET.md "Approaches as flown"):

- "intercept": a random lateral start offset and a localizer capture law (aim at the centreline
  `localizer_lookahead_m` ahead, track rate towards it with time constant 5 s, coordinated turns with bank limited
  to `max_bank_deg` and roll rate to `max_roll_rate_deg_s`; critically damped, no overshoot), and a smooth (C2)
  capture of a random altitude offset onto the profile: level at the final approach fix's altitude, glide-slope
  capture from below (profile.VerticalProfile), the glide path to the threshold crossing height.
- "straight_in": established on the localizer and glide path from before the start: the guided path is the
  centreline and the glide path itself (no level segment, no capture); only the errors below move it off.
- on both: slowly varying flight-technical error per axis with a per-approach bias (fte.FlightTechnicalError, one
  sigma drawn per approach at 10 NM, shrinking towards the threshold), the small turbulence wander (bounded sums
  of sines, fading to zero at the threshold), and the fixed `lateral_offset_m` / `vertical_offset_m` (held over
  the whole approach; out-of-distribution tests).
- speed: true airspeed `start_speed_kt` held, then a smooth deceleration between `decel_start_dtt_nm` (8) and
  `decel_end_dtt_nm` (4; about 1,300 ft, before the 1,000 ft stabilisation gate) to the type's final-approach
  speed (OpenAP WRAP range, `approach_speed_model`) plus `approach_speed_offset_kt`; `speed_offset_kt` is added to
  every speed of the schedule (profile.SpeedSchedule).
- wind: constant per approach in runway axes (`headwind_kt`, `crosswind_kt`; wind.Wind). Guidance holds the ground
  track; ground speed is airspeed plus the wind along the track, and the aircraft crabs: heading = track + crab,
  crab = -asin(wind across the track / airspeed).
- attitude from the final geodetic path: track and ground speed from the ECEF velocity rotated into each sample's
  own ENU frame (true north, no grid convergence), heading = track + crab, pitch = air-relative flight path angle
  (asin(vertical speed / airspeed)) + angle of attack, bank = atan(V * heading rate / g). The angle of attack scales
  as (V_app / V)^2 from the type's approach value (steady lift at one configuration; flap changes are not modelled).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from towerkit.descriptors.models import Airport
from towerkit.errors import DataError
from towerkit.geo import METRES_PER_NM, RunwayFrame, geodetic_to_ecef
from towerkit.sim.flight.aircraft import KNOTS_PER_MPS, AircraftType, aircraft_type
from towerkit.camera.attitude import ecef_to_enu_rotations
from towerkit.sim.flight.fte import FlightTechnicalError
from towerkit.sim.flight.profile import (
    SMOOTHSTEP_MAX_SLOPE,
    SpeedSchedule,
    Wander,
    altitude_capture_up_m,
    vertical_profile,
    wander_fade,
)
from towerkit.sim.flight.wind import Wind

GRAVITY_MPS2 = 9.80665
Range = tuple[float, float]


class ApproachConfig(BaseModel):
    """How approaches are flown and randomised (ranges are uniform [low, high]; docs/DATASET.md "Approaches as flown")."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    aircraft: str = "B738"
    fps: Annotated[float, Field(gt=0.0, le=240.0)] = 30.0
    start_dtt_nm: Annotated[float, Field(gt=0.5, le=30.0)] = 10.0
    family: Literal["intercept", "straight_in", "mixed"] = "mixed"
    straight_in_fraction: Annotated[float, Field(ge=0.0, le=1.0)] = 0.5
    start_cross_m: Range = (-400.0, 400.0)
    start_altitude_offset_m: Range = (-60.0, 60.0)
    start_speed_kt: Range = (170.0, 210.0)
    approach_speed_model: Literal["type_default", "type_range"] = "type_range"
    approach_speed_offset_kt: Range = (0.0, 0.0)
    speed_offset_kt: Annotated[float, Field(ge=-60.0, le=60.0)] = 0.0
    decel_start_dtt_nm: Annotated[float, Field(gt=0.0)] = 8.0
    decel_end_dtt_nm: Annotated[float, Field(ge=0.0)] = 4.0
    localizer_lookahead_m: Annotated[float, Field(gt=100.0)] = 1800.0
    max_intercept_deg: Annotated[float, Field(gt=0.0, le=60.0)] = 30.0
    max_bank_deg: Annotated[float, Field(gt=0.0, le=45.0)] = 25.0
    max_roll_rate_deg_s: Annotated[float, Field(gt=0.0, le=30.0)] = 5.0
    max_vertical_speed_mps: Annotated[float, Field(gt=0.0, le=30.0)] = 5.0
    min_altitude_capture_m: Annotated[float, Field(gt=0.0)] = 1000.0
    glide_slope_transition_m: Annotated[float, Field(ge=0.0, le=5000.0)] = 1000.0
    default_intercept_nm: Annotated[float, Field(gt=0.5, le=30.0)] = 7.0
    lateral_fte_m: Range = (10.0, 60.0)
    vertical_fte_m: Range = (3.0, 25.0)
    lateral_fte_floor_m: Annotated[float, Field(ge=0.0, le=50.0)] = 3.0
    vertical_fte_floor_m: Annotated[float, Field(ge=0.0, le=20.0)] = 1.0
    lateral_fte_period_s: Range = (80.0, 480.0)
    vertical_fte_period_s: Range = (90.0, 360.0)
    fte_bias_share: Annotated[float, Field(ge=0.0, le=1.0)] = 0.4
    lateral_offset_m: Annotated[float, Field(ge=-2000.0, le=2000.0)] = 0.0
    vertical_offset_m: Annotated[float, Field(ge=-500.0, le=500.0)] = 0.0
    headwind_kt: Range = (-5.0, 20.0)
    crosswind_kt: Range = (-15.0, 15.0)
    lateral_wander_m: Annotated[float, Field(ge=0.0, le=50.0)] = 6.0
    vertical_wander_m: Annotated[float, Field(ge=0.0, le=20.0)] = 2.5
    lateral_wander_band_hz: Range = (1.0 / 90.0, 1.0 / 20.0)
    vertical_wander_band_hz: Range = (1.0 / 40.0, 1.0 / 10.0)
    wander_fade_nm: Annotated[float, Field(ge=0.0, le=10.0)] = 1.5

    @field_validator(
        "start_cross_m", "start_altitude_offset_m", "start_speed_kt", "approach_speed_offset_kt",
        "lateral_wander_band_hz", "vertical_wander_band_hz", "lateral_fte_m", "vertical_fte_m",
        "lateral_fte_period_s", "vertical_fte_period_s", "headwind_kt", "crosswind_kt",
    )
    @classmethod
    def _ordered(cls, value: Range) -> Range:
        low, high = value
        if not (math.isfinite(low) and math.isfinite(high) and low <= high):
            raise ValueError(f"a range must be two finite numbers [low, high] with low <= high (got {list(value)})")
        return value

    @model_validator(mode="after")
    def _consistent(self) -> "ApproachConfig":
        if self.decel_end_dtt_nm >= self.decel_start_dtt_nm:
            raise ValueError(
                f"decel_end_dtt_nm ({self.decel_end_dtt_nm}) must be below decel_start_dtt_nm ({self.decel_start_dtt_nm})"
            )
        if self.start_speed_kt[0] + self.speed_offset_kt <= 60.0 or self.lateral_wander_band_hz[0] <= 0.0 or self.vertical_wander_band_hz[0] <= 0.0:
            raise ValueError("start speeds (with speed_offset_kt) must exceed 60 kt and wander frequencies must be positive")
        if self.lateral_fte_m[0] < 0.0 or self.vertical_fte_m[0] < 0.0:
            raise ValueError("FTE amplitudes (lateral_fte_m, vertical_fte_m) must be >= 0")
        if self.lateral_fte_period_s[0] < 10.0 or self.vertical_fte_period_s[0] < 10.0:
            raise ValueError("FTE periods (lateral_fte_period_s, vertical_fte_period_s) must be >= 10 s (slowly varying)")
        wind = max(abs(w) for w in (*self.headwind_kt, *self.crosswind_kt))
        if wind > 50.0:
            raise ValueError(f"headwind_kt and crosswind_kt must stay within +-50 kt (got {wind:g})")
        return self


TRAJECTORY_FIELDS = (
    "t_s", "lat_deg", "lon_deg", "h_ell_m", "h_msl_m", "along_m", "cross_m", "up_m", "dtt_nm", "gs_mps",
    "track_deg", "heading_deg", "pitch_deg", "bank_deg",
)


@dataclass(frozen=True)
class Trajectory:
    """One approach sampled at a fixed rate: equal-length read-only float64 arrays (the truth.csv columns).

    Heights: h_ell_m ellipsoidal, h_msl_m = h_ell_m - geoid undulation; along/cross/up in the runway frame; dtt_nm to
    touchdown; gs_mps horizontal ground speed; track_deg (ground track) and heading_deg (where the nose points; the
    body yaw) true, 0-360; pitch and bank in degrees. heading_deg None means no wind: heading = track (tables
    written before heading_deg existed).
    """

    t_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    h_ell_m: np.ndarray
    h_msl_m: np.ndarray
    along_m: np.ndarray
    cross_m: np.ndarray
    up_m: np.ndarray
    dtt_nm: np.ndarray
    gs_mps: np.ndarray
    track_deg: np.ndarray
    pitch_deg: np.ndarray
    bank_deg: np.ndarray
    heading_deg: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.heading_deg is None:
            object.__setattr__(self, "heading_deg", self.track_deg)
        lengths = set()
        for f in fields(self):
            array = np.array(getattr(self, f.name), dtype=np.float64).reshape(-1)  # an owned copy
            array.setflags(write=False)
            object.__setattr__(self, f.name, array)
            lengths.add(array.shape[0])
        if len(lengths) != 1:
            raise DataError(f"trajectory arrays differ in length: {sorted(lengths)}")

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    def slice(self, start: int | None = None, stop: int | None = None, step: int | None = None) -> "Trajectory":
        """Samples [start:stop:step] as a new Trajectory (e.g. the first seconds for tests or short renders)."""
        window = slice(start, stop, step)
        return Trajectory(**{name: getattr(self, name)[window] for name in TRAJECTORY_FIELDS})

    def columns(self) -> dict[str, np.ndarray]:
        """Name -> array, in truth.csv order."""
        return {name: getattr(self, name) for name in TRAJECTORY_FIELDS}

    @classmethod
    def from_columns(cls, columns: dict[str, np.ndarray]) -> "Trajectory":
        """From truth columns; a table without heading_deg (written before wind existed) gets heading = track."""
        missing = [name for name in TRAJECTORY_FIELDS if name not in columns and name != "heading_deg"]
        if missing:
            raise DataError(f"trajectory columns missing: {missing}")
        return cls(**{name: np.asarray(columns[name], dtype=np.float64) for name in TRAJECTORY_FIELDS if name in columns})


@dataclass(frozen=True)
class ApproachParameters:
    """The per-approach draws that, with the seed and the config, identify a trajectory (scenarios.csv columns)."""

    family: str
    lateral_fte_m: float
    vertical_fte_m: float
    headwind_kt: float
    crosswind_kt: float

    def record(self) -> dict[str, object]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class _Draw:
    """The random choices of one approach, drawn in a fixed order from the caller's generator.

    Every draw is made whatever the config selects (family, speed model), so two configs that differ only in such a
    choice or in the fixed offsets fly the same random approach.
    """

    cross_m: float
    altitude_offset_m: float
    start_speed_kt: float
    approach_speed_offset_kt: float
    approach_speed_unit: float
    lateral: Wander
    vertical: Wander
    straight_in: bool
    lateral_fte: FlightTechnicalError
    vertical_fte: FlightTechnicalError
    wind: Wind

    @classmethod
    def from_rng(cls, config: ApproachConfig, rng: np.random.Generator) -> "_Draw":
        cross = rng.uniform(*config.start_cross_m)
        offset = rng.uniform(*config.start_altitude_offset_m)
        speed = rng.uniform(*config.start_speed_kt)
        approach = rng.uniform(*config.approach_speed_offset_kt)
        approach_unit = rng.uniform()
        lateral = Wander.draw(rng, config.lateral_wander_m, config.lateral_wander_band_hz)
        vertical = Wander.draw(rng, config.vertical_wander_m, config.vertical_wander_band_hz)
        family_unit = rng.uniform()
        straight_in = config.family == "straight_in" or (config.family == "mixed" and family_unit < config.straight_in_fraction)
        lateral_fte = FlightTechnicalError.draw(
            rng, config.lateral_fte_m, config.lateral_fte_floor_m, config.fte_bias_share, config.lateral_fte_period_s
        )
        vertical_fte = FlightTechnicalError.draw(
            rng, config.vertical_fte_m, config.vertical_fte_floor_m, config.fte_bias_share, config.vertical_fte_period_s
        )
        headwind = rng.uniform(*config.headwind_kt)
        crosswind = rng.uniform(*config.crosswind_kt)
        wind = Wind(float(headwind) / KNOTS_PER_MPS, float(crosswind) / KNOTS_PER_MPS)
        return cls(
            float(cross), float(offset), float(speed), float(approach), float(approach_unit), lateral, vertical,
            bool(straight_in), lateral_fte, vertical_fte, wind,
        )

    def parameters(self) -> ApproachParameters:
        return ApproachParameters(
            "straight_in" if self.straight_in else "intercept", self.lateral_fte.sigma_10nm_m,
            self.vertical_fte.sigma_10nm_m, self.wind.headwind_mps * KNOTS_PER_MPS, self.wind.crosswind_mps * KNOTS_PER_MPS,
        )


def _fly_lateral(
    config: ApproachConfig, start_along_m: float, start_cross_m: float, airspeed_of_along, wind: Wind,
    min_speed_mps: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the localizer capture (midpoint rule at the frame rate) until the threshold; (along, cross) arrays.

    The state's track is the ground track; the ground speed along it is the airspeed with the wind (wind.Wind)."""
    dt = 1.0 / config.fps
    lookahead = config.localizer_lookahead_m
    max_intercept = math.radians(config.max_intercept_deg)
    max_bank = math.radians(config.max_bank_deg)
    max_roll_rate = math.radians(config.max_roll_rate_deg_s)
    tau_track, tau_bank = 5.0, 1.0

    def derivative(state: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        x, y, psi, phi = state
        v = wind.ground_speed_mps(airspeed_of_along(x), psi)
        psi_cmd = max(-max_intercept, min(max_intercept, -math.atan(y / lookahead)))
        bank_cmd = math.atan(v * (psi_cmd - psi) / tau_track / GRAVITY_MPS2)
        bank_cmd = max(-max_bank, min(max_bank, bank_cmd))
        roll_rate = max(-max_roll_rate, min(max_roll_rate, (bank_cmd - phi) / tau_bank))
        return v * math.cos(psi), v * math.sin(psi), GRAVITY_MPS2 * math.tan(phi) / v, roll_rate

    state = (start_along_m, start_cross_m, 0.0, 0.0)
    along, cross = [state[0]], [state[1]]
    # Along-track progress is at least min speed x cos(max intercept) per second, so this many steps always suffice.
    limit = int(math.ceil(-start_along_m / (min_speed_mps * math.cos(max_intercept) * dt))) + 10
    for _ in range(limit):
        k1 = derivative(state)
        mid = tuple(s + 0.5 * dt * d for s, d in zip(state, k1))
        k2 = derivative(mid)  # type: ignore[arg-type]
        nxt = tuple(s + dt * d for s, d in zip(state, k2))
        if nxt[0] > 0.0:
            return np.asarray(along), np.asarray(cross)
        state = nxt  # type: ignore[assignment]
        along.append(state[0])
        cross.append(state[1])
    raise DataError(f"the approach did not reach the threshold in {limit} steps (from along {start_along_m:.0f} m)")


def _attitude(
    lat: np.ndarray, lon: np.ndarray, h_ell: np.ndarray, t: np.ndarray, crab_deg: np.ndarray, airspeed_mps: np.ndarray,
    aoa_app_deg: float, v_app_mps: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(gs_mps, track_deg, heading_deg, pitch_deg, bank_deg) from the geodetic path via ECEF velocities in each local
    ENU frame, the crab angle and the airspeed of each sample."""
    ecef = np.stack(geodetic_to_ecef(lat, lon, h_ell), axis=1)
    edge = 2 if len(t) >= 3 else 1
    velocity_ecef = np.gradient(ecef, t, axis=0, edge_order=edge)
    velocity_enu = np.einsum("nij,nj->ni", ecef_to_enu_rotations(lat, lon), velocity_ecef)
    east, north, up = velocity_enu.T
    gs = np.hypot(east, north)
    track = np.arctan2(east, north)
    heading = track + np.radians(crab_deg)
    gamma_air = np.arcsin(np.clip(up / airspeed_mps, -1.0, 1.0))
    heading_rate = np.gradient(np.unwrap(heading), t, edge_order=edge)
    bank = np.arctan(airspeed_mps * heading_rate / GRAVITY_MPS2)
    aoa = np.clip(aoa_app_deg * (v_app_mps / airspeed_mps) ** 2, 0.0, 15.0)
    return gs, np.degrees(track) % 360.0, np.degrees(heading) % 360.0, np.degrees(gamma_air) + aoa, np.degrees(bank)


def _approach_speed_kt(config: ApproachConfig, aircraft: AircraftType, draw: _Draw) -> float:
    """The final-approach airspeed: the type's WRAP default, or uniform over its WRAP range; plus the drawn offset."""
    if config.approach_speed_model == "type_default":
        base = aircraft.approach_speed_kt
    else:
        low, high = aircraft.approach_speed_min_kt, aircraft.approach_speed_max_kt
        base = low + (high - low) * draw.approach_speed_unit
    return base + draw.approach_speed_offset_kt


def fly_approach(
    airport: Airport, runway_designator: str, config: ApproachConfig, rng: np.random.Generator
) -> tuple[Trajectory, ApproachParameters]:
    """Fly one randomised final approach (see the module docstring); the trajectory and the draws that identify it."""
    frame = RunwayFrame.of(airport, runway_designator)
    aircraft = aircraft_type(config.aircraft)
    draw = _Draw.from_rng(config, rng)
    touchdown = frame.touchdown_along_m
    start_along = float(frame.along_for_touchdown_distance_m(config.start_dtt_nm))
    if start_along >= -2.0 * aircraft.approach_speed_mps / config.fps:
        raise DataError(
            f"start_dtt_nm {config.start_dtt_nm} NM is not before the threshold of {airport.icao} {runway_designator} "
            f"(touchdown is {touchdown / METRES_PER_NM:.2f} NM past it); start farther out"
        )
    schedule = SpeedSchedule(
        (draw.start_speed_kt + config.speed_offset_kt) / KNOTS_PER_MPS,
        (_approach_speed_kt(config, aircraft, draw) + config.speed_offset_kt) / KNOTS_PER_MPS,
        config.decel_start_dtt_nm,
        config.decel_end_dtt_nm,
    )

    def airspeed_of_along(x: float) -> float:
        return schedule.speed_at((touchdown - x) / METRES_PER_NM)

    min_speed = min(schedule.start_mps, schedule.approach_mps) - math.hypot(draw.wind.headwind_mps, draw.wind.crosswind_mps)
    if min_speed <= 10.0:
        raise DataError(f"the wind ({draw.wind}) leaves no forward ground speed at airspeed {min(schedule.start_mps, schedule.approach_mps):.0f} m/s")
    start_cross = 0.0 if draw.straight_in else draw.cross_m
    along, guided_cross = _fly_lateral(config, start_along, start_cross, airspeed_of_along, draw.wind, min_speed)
    t = np.arange(len(along)) / config.fps
    profile = vertical_profile(frame, config.default_intercept_nm, config.glide_slope_transition_m)
    if draw.straight_in:
        guided_up = profile.glide_path_up_m(along)
    else:
        capture_m = max(
            config.min_altitude_capture_m,
            SMOOTHSTEP_MAX_SLOPE * abs(draw.altitude_offset_m) * airspeed_of_along(start_along) / config.max_vertical_speed_mps,
        )
        guided_up = profile.up_m(along) + altitude_capture_up_m(along, start_along, draw.altitude_offset_m, capture_m)
    fade = wander_fade(along, config.wander_fade_nm * METRES_PER_NM)
    distance = np.maximum(-along, 0.0)
    up = guided_up + draw.vertical_fte.at(t, distance) + draw.vertical.at(t) * fade + config.vertical_offset_m
    cross = guided_cross + draw.lateral_fte.at(t, distance) + draw.lateral.at(t) * fade + config.lateral_offset_m
    lat, lon, h_ell = frame.runway_to_geodetic(along, cross, up)
    edge = 2 if len(t) >= 3 else 1
    ground_track = np.arctan2(np.gradient(cross, t, edge_order=edge), np.gradient(along, t, edge_order=edge))
    airspeed = schedule.speed_mps(frame.distance_to_touchdown_nm(along))
    crab = np.degrees(draw.wind.crab_rad(airspeed, ground_track))
    gs, track, heading, pitch, bank = _attitude(
        lat, lon, h_ell, t, crab, airspeed, aircraft.angle_of_attack_deg, schedule.approach_mps
    )
    trajectory = Trajectory(
        t_s=t, lat_deg=lat, lon_deg=lon, h_ell_m=h_ell, h_msl_m=h_ell - airport.geoid_undulation_m,
        along_m=along, cross_m=cross, up_m=up, dtt_nm=frame.distance_to_touchdown_nm(along), gs_mps=gs,
        track_deg=track, heading_deg=heading, pitch_deg=pitch, bank_deg=bank,
    )
    return trajectory, draw.parameters()


def simulate_approach(
    airport: Airport, runway_designator: str, config: ApproachConfig, rng: np.random.Generator
) -> Trajectory:
    """Fly one randomised final approach to `runway_designator` of `airport` (see the module docstring)."""
    return fly_approach(airport, runway_designator, config, rng)[0]
