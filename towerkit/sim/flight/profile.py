"""Pure pieces of an approach, as functions of the along-track position (runway frame, metres; negative before the
threshold): the vertical profile from the runway's fixes and glide path, the speed schedule, and the smooth wander.

All are vectorised numpy functions with no state, so trajectories are reproducible and each piece is testable alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from towerkit.errors import DataError
from towerkit.geo import METRES_PER_FT, METRES_PER_NM, RunwayFrame


def smoothstep(t: np.ndarray | float) -> np.ndarray:
    """Quintic smoothstep on [0, 1] (clamped outside): value, slope and curvature are continuous (C2)."""
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
    return t * t * t * (t * (6.0 * t - 15.0) + 10.0)


SMOOTHSTEP_MAX_SLOPE = 1.875  # max of d/dt smoothstep(t), at t = 1/2


@dataclass(frozen=True)
class VerticalProfile:
    """Level at `level_up_m` (height above the threshold) until the glide path comes down to it, then the glide path.

    The corner is rounded over `transition_m` centred on the intercept: the slope goes from level to the glide path's
    along a quintic smoothstep, so the aircraft starts down half a transition early and joins the glide path from
    below (the slope is monotonic, so the curve never lies above min(level, glide path)), and the vertical
    acceleration is continuous at both ends (a parabola would step it). Far out, the runway's glide path is above the
    level segment (capture from below).
    """

    level_up_m: float
    tch_m: float
    tan_glide: float
    transition_m: float

    @property
    def intercept_along_m(self) -> float:
        """Where the glide path reaches the level altitude (negative: before the threshold)."""
        return (self.tch_m - self.level_up_m) / self.tan_glide

    @property
    def level_end_along_m(self) -> float:
        """Last along position of the exactly level part (the descent starts after it)."""
        return self.intercept_along_m - self.transition_m / 2.0

    def glide_path_up_m(self, along_m: np.ndarray | float) -> np.ndarray:
        return self.tch_m - np.asarray(along_m, dtype=np.float64) * self.tan_glide

    def up_m(self, along_m: np.ndarray | float) -> np.ndarray:
        """Nominal height above the threshold at each along position."""
        along = np.asarray(along_m, dtype=np.float64)
        start = self.level_end_along_m
        if self.transition_m <= 0.0:
            return np.minimum(self.level_up_m, self.glide_path_up_m(along))
        u = np.clip(along - start, 0.0, self.transition_m) / self.transition_m
        # The integral of smoothstep from 0 to u (1/2 at u = 1: the same end point as the parabola it replaces).
        fillet = self.level_up_m - self.tan_glide * self.transition_m * u**4 * (u * (u - 3.0) + 2.5)
        return np.where(along <= start + self.transition_m, fillet, self.glide_path_up_m(along))


def level_altitude_up_m(frame: RunwayFrame, default_intercept_nm: float) -> float:
    """Height above the threshold of the level segment: the altitude of the farthest `at` fix (the final approach
    point), else of the farthest fix, else the glide path's height `default_intercept_nm` from the threshold."""
    fixes = frame.runway.approach
    at_fixes = [fix for fix in fixes if fix.kind == "at"] or list(fixes)
    if at_fixes:
        fix = max(at_fixes, key=lambda f: f.distance_nm)
        level = fix.altitude_ft * METRES_PER_FT - frame.runway.threshold.elevation_m
        where = f"fix {fix.name} ({fix.altitude_ft:g} ft MSL)"
    else:
        level = float(frame.glide_path_up_m(-default_intercept_nm * METRES_PER_NM))
        where = f"the glide path {default_intercept_nm:g} NM out"
    tch = frame.runway.ils.tch_m
    if level <= tch:
        raise DataError(
            f"runway {frame.runway.designator}: level altitude from {where} is {level:.0f} m above the threshold, "
            f"not above the threshold crossing height {tch:g} m; fix the approach fixes in the airport descriptor"
        )
    return float(level)


def vertical_profile(frame: RunwayFrame, default_intercept_nm: float, transition_m: float) -> VerticalProfile:
    """The nominal vertical profile of one runway end (see VerticalProfile)."""
    ils = frame.runway.ils
    return VerticalProfile(
        level_altitude_up_m(frame, default_intercept_nm), ils.tch_m, math.tan(math.radians(ils.glide_slope_deg)), transition_m
    )


def altitude_capture_up_m(
    along_m: np.ndarray, start_along_m: float, offset_m: float, capture_m: float
) -> np.ndarray:
    """The part of the start altitude offset left at each along position: offset at the start, 0 after capture_m."""
    return offset_m * (1.0 - smoothstep((np.asarray(along_m, float) - start_along_m) / capture_m))


@dataclass(frozen=True)
class SpeedSchedule:
    """Ground speed (m/s) by distance to touchdown: start speed, then a smooth deceleration to the approach speed."""

    start_mps: float
    approach_mps: float
    decel_start_dtt_nm: float
    decel_end_dtt_nm: float

    def speed_mps(self, dtt_nm: np.ndarray | float) -> np.ndarray:
        progress = (self.decel_start_dtt_nm - np.asarray(dtt_nm, float)) / (self.decel_start_dtt_nm - self.decel_end_dtt_nm)
        return self.start_mps + (self.approach_mps - self.start_mps) * smoothstep(progress)

    def speed_at(self, dtt_nm: float) -> float:
        """Scalar `speed_mps` in plain Python (the integrator calls it twice a step; numpy scalars are slow)."""
        t = min(1.0, max(0.0, (self.decel_start_dtt_nm - dtt_nm) / (self.decel_start_dtt_nm - self.decel_end_dtt_nm)))
        return self.start_mps + (self.approach_mps - self.start_mps) * (t * t * t * (t * (6.0 * t - 15.0) + 10.0))


@dataclass(frozen=True)
class Wander:
    """Turbulence-like wander: a sum of sines with random frequencies in a band and random phases.

    Smooth (all derivatives exist) and bounded by construction: |wander| <= peak_m.
    """

    peak_m: float
    frequencies_hz: np.ndarray
    phases_rad: np.ndarray

    @classmethod
    def draw(cls, rng: np.random.Generator, peak_m: float, band_hz: tuple[float, float], components: int = 5) -> "Wander":
        frequencies = rng.uniform(band_hz[0], band_hz[1], size=components)
        phases = rng.uniform(0.0, 2.0 * np.pi, size=components)
        return cls(float(peak_m), frequencies, phases)

    def at(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=np.float64)[..., None]
        amplitude = self.peak_m / len(self.frequencies_hz)
        return amplitude * np.sin(2.0 * np.pi * self.frequencies_hz * t + self.phases_rad).sum(axis=-1)


def wander_fade(along_m: np.ndarray, fade_m: float) -> np.ndarray:
    """1 far out, smoothly down to 0 at the threshold over the last `fade_m` metres."""
    if fade_m <= 0.0:
        return np.where(np.asarray(along_m) < 0.0, 1.0, 0.0)
    return smoothstep(-np.asarray(along_m, dtype=np.float64) / fade_m)
