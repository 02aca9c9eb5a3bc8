"""Final-approach trajectories for any runway end of any airport descriptor, sampled at the cameras' frame rate.

The flight is integrated in the runway frame (along/cross/up, docs/ARCHITECTURE.md) and converted once with
`RunwayFrame.runway_to_geodetic`. It starts `start_dtt_nm` from touchdown with a random lateral offset, altitude offset
and speed, parallel to the runway course, and ends at the last sample before the threshold (along = 0):

- lateral: a localizer capture law (aim at the centreline `localizer_lookahead_m` ahead, track rate towards it with
  time constant 5 s, coordinated turns with bank limited to `max_bank_deg` and roll rate to `max_roll_rate_deg_s`);
  critically damped, so the offset decays without overshoot well before 2 NM.
- vertical: a smooth (C2) capture of the start offset onto the profile, level at the final approach fix's altitude,
  glide-slope capture from below (profile.VerticalProfile), the glide path to the threshold crossing height.
- speed: `start_speed_kt` (~180 kt) held, then a smooth deceleration between `decel_start_dtt_nm` (8) and
  `decel_end_dtt_nm` (4; about 1,300 ft, before the 1,000 ft stabilisation gate) to the type's approach speed plus
  `approach_speed_offset_kt` (profile.SpeedSchedule).
- wander: bounded sums of sines in cross and up (a few metres), fading to zero at the threshold.
- attitude from the final geodetic path: track and flight path angle from the ECEF velocity rotated into each sample's
  own ENU frame (true north, no grid convergence), pitch = flight path angle + angle of attack, bank = atan(V * turn
  rate / g). The angle of attack scales as (V_app / V)^2 from the type's approach value (steady lift at one
  configuration; flap changes are not modelled).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from towerkit.descriptors.models import Airport
from towerkit.errors import DataError
from towerkit.geo import METRES_PER_NM, RunwayFrame, geodetic_to_ecef
from towerkit.sim.flight.aircraft import KNOTS_PER_MPS, aircraft_type
from towerkit.sim.flight.attitude import ecef_to_enu_rotations
from towerkit.sim.flight.profile import (
    SMOOTHSTEP_MAX_SLOPE,
    SpeedSchedule,
    Wander,
    altitude_capture_up_m,
    vertical_profile,
    wander_fade,
)

GRAVITY_MPS2 = 9.80665
Range = tuple[float, float]


class ApproachConfig(BaseModel):
    """How approaches are flown and randomised (ranges are uniform [low, high])."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    aircraft: str = "B738"
    fps: Annotated[float, Field(gt=0.0, le=240.0)] = 30.0
    start_dtt_nm: Annotated[float, Field(gt=0.5, le=30.0)] = 10.0
    start_cross_m: Range = (-400.0, 400.0)
    start_altitude_offset_m: Range = (-60.0, 60.0)
    start_speed_kt: Range = (165.0, 190.0)
    approach_speed_offset_kt: Range = (0.0, 5.0)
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
    lateral_wander_m: Annotated[float, Field(ge=0.0, le=50.0)] = 6.0
    vertical_wander_m: Annotated[float, Field(ge=0.0, le=20.0)] = 2.5
    lateral_wander_band_hz: Range = (1.0 / 90.0, 1.0 / 20.0)
    vertical_wander_band_hz: Range = (1.0 / 40.0, 1.0 / 10.0)
    wander_fade_nm: Annotated[float, Field(ge=0.0, le=10.0)] = 1.5

    @field_validator(
        "start_cross_m", "start_altitude_offset_m", "start_speed_kt", "approach_speed_offset_kt",
        "lateral_wander_band_hz", "vertical_wander_band_hz",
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
        if self.start_speed_kt[0] <= 60.0 or self.lateral_wander_band_hz[0] <= 0.0 or self.vertical_wander_band_hz[0] <= 0.0:
            raise ValueError("start speeds must exceed 60 kt and wander frequencies must be positive")
        return self


TRAJECTORY_FIELDS = (
    "t_s", "lat_deg", "lon_deg", "h_ell_m", "h_msl_m", "along_m", "cross_m", "up_m", "dtt_nm", "gs_mps",
    "track_deg", "pitch_deg", "bank_deg",
)


@dataclass(frozen=True)
class Trajectory:
    """One approach sampled at a fixed rate: equal-length read-only float64 arrays (the truth.csv columns).

    Heights: h_ell_m ellipsoidal, h_msl_m = h_ell_m - geoid undulation; along/cross/up in the runway frame; dtt_nm to
    touchdown; gs_mps horizontal ground speed; track_deg true (0-360), pitch and bank in degrees.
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

    def __post_init__(self) -> None:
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
        missing = [name for name in TRAJECTORY_FIELDS if name not in columns]
        if missing:
            raise DataError(f"trajectory columns missing: {missing}")
        return cls(**{name: np.asarray(columns[name], dtype=np.float64) for name in TRAJECTORY_FIELDS})


@dataclass(frozen=True)
class _Draw:
    """The random choices of one approach, drawn in a fixed order from the caller's generator."""

    cross_m: float
    altitude_offset_m: float
    start_speed_kt: float
    approach_speed_offset_kt: float
    lateral: Wander
    vertical: Wander

    @classmethod
    def from_rng(cls, config: ApproachConfig, rng: np.random.Generator) -> "_Draw":
        cross = rng.uniform(*config.start_cross_m)
        offset = rng.uniform(*config.start_altitude_offset_m)
        speed = rng.uniform(*config.start_speed_kt)
        approach = rng.uniform(*config.approach_speed_offset_kt)
        lateral = Wander.draw(rng, config.lateral_wander_m, config.lateral_wander_band_hz)
        vertical = Wander.draw(rng, config.vertical_wander_m, config.vertical_wander_band_hz)
        return cls(float(cross), float(offset), float(speed), float(approach), lateral, vertical)


def _fly_lateral(
    config: ApproachConfig, start_along_m: float, start_cross_m: float, speed_of_along, min_speed_mps: float
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the localizer capture (midpoint rule at the frame rate) until the threshold; (along, cross) arrays."""
    dt = 1.0 / config.fps
    lookahead = config.localizer_lookahead_m
    max_intercept = math.radians(config.max_intercept_deg)
    max_bank = math.radians(config.max_bank_deg)
    max_roll_rate = math.radians(config.max_roll_rate_deg_s)
    tau_track, tau_bank = 5.0, 1.0

    def derivative(state: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        x, y, psi, phi = state
        v = speed_of_along(x)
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
    lat: np.ndarray, lon: np.ndarray, h_ell: np.ndarray, t: np.ndarray, aoa_app_deg: float, v_app_mps: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(gs_mps, track_deg, pitch_deg, bank_deg) from the geodetic path via ECEF velocities in each local ENU frame."""
    ecef = np.stack(geodetic_to_ecef(lat, lon, h_ell), axis=1)
    edge = 2 if len(t) >= 3 else 1
    velocity_ecef = np.gradient(ecef, t, axis=0, edge_order=edge)
    velocity_enu = np.einsum("nij,nj->ni", ecef_to_enu_rotations(lat, lon), velocity_ecef)
    east, north, up = velocity_enu.T
    gs = np.hypot(east, north)
    track = np.arctan2(east, north)
    gamma = np.arctan2(up, gs)
    turn_rate = np.gradient(np.unwrap(track), t, edge_order=edge)
    bank = np.arctan(gs * turn_rate / GRAVITY_MPS2)
    aoa = np.clip(aoa_app_deg * (v_app_mps / gs) ** 2, 0.0, 15.0)
    return gs, np.degrees(track) % 360.0, np.degrees(gamma) + aoa, np.degrees(bank)


def simulate_approach(
    airport: Airport, runway_designator: str, config: ApproachConfig, rng: np.random.Generator
) -> Trajectory:
    """Fly one randomised final approach to `runway_designator` of `airport` (see the module docstring)."""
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
        draw.start_speed_kt / KNOTS_PER_MPS,
        (aircraft.approach_speed_kt + draw.approach_speed_offset_kt) / KNOTS_PER_MPS,
        config.decel_start_dtt_nm,
        config.decel_end_dtt_nm,
    )

    def speed_of_along(x: float) -> float:
        return schedule.speed_at((touchdown - x) / METRES_PER_NM)

    min_speed = min(schedule.start_mps, schedule.approach_mps)
    along, guided_cross = _fly_lateral(config, start_along, draw.cross_m, speed_of_along, min_speed)
    t = np.arange(len(along)) / config.fps
    profile = vertical_profile(frame, config.default_intercept_nm, config.glide_slope_transition_m)
    capture_m = max(
        config.min_altitude_capture_m,
        SMOOTHSTEP_MAX_SLOPE * abs(draw.altitude_offset_m) * speed_of_along(start_along) / config.max_vertical_speed_mps,
    )
    fade = wander_fade(along, config.wander_fade_nm * METRES_PER_NM)
    up = profile.up_m(along) + altitude_capture_up_m(along, start_along, draw.altitude_offset_m, capture_m)
    up = up + draw.vertical.at(t) * fade
    cross = guided_cross + draw.lateral.at(t) * fade
    lat, lon, h_ell = frame.runway_to_geodetic(along, cross, up)
    gs, track, pitch, bank = _attitude(lat, lon, h_ell, t, aircraft.angle_of_attack_deg, schedule.approach_mps)
    return Trajectory(
        t_s=t, lat_deg=lat, lon_deg=lon, h_ell_m=h_ell, h_msl_m=h_ell - airport.geoid_undulation_m,
        along_m=along, cross_m=cross, up_m=up, dtt_nm=frame.distance_to_touchdown_nm(along), gs_mps=gs,
        track_deg=track, pitch_deg=pitch, bank_deg=bank,
    )
