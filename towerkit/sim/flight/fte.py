"""Flight-technical error (FTE): how far a real aircraft strays from the path it is guided along, per axis.

Real approaches are not flown on the localiser centreline and glide path: the autopilot or pilot holds the aircraft
within a fraction of a dot, and a dot is an angle (ILS deviations are angular), so the error in metres shrinks
towards the threshold. Each approach draws one amplitude `sigma_10nm_m` (one sigma at `REFERENCE_NM`); the error
at distance d from the threshold is

    fte(t) = sigma(d(t)) * (sqrt(bias_share) * bias + sqrt(1 - bias_share) * u(t)),
    sigma(d) = sqrt(floor^2 + (sigma_10nm * d / 10 NM)^2)          (proportional far out, `floor_m` at the threshold)

with `bias` one standard normal per approach (clipped to +-`BIAS_CLIP`: an aircraft consistently a little high or
left, in angle) and u(t) a unit-variance sum of sines with random periods in a band and random phases (slowly
varying, smooth: every derivative exists, so attitude derived from the path stays physical). |u| <= sqrt(2 K).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from towerkit.geo import METRES_PER_NM

REFERENCE_NM = 10.0
BIAS_CLIP = 2.5
COMPONENTS = 4


@dataclass(frozen=True)
class FlightTechnicalError:
    """One axis' FTE of one approach (see the module docstring); `at(t, distance)` gives metres."""

    sigma_10nm_m: float
    floor_m: float
    bias_share: float
    bias: float
    frequencies_hz: np.ndarray
    phases_rad: np.ndarray

    @classmethod
    def draw(
        cls, rng: np.random.Generator, sigma_range_m: tuple[float, float], floor_m: float, bias_share: float,
        period_range_s: tuple[float, float],
    ) -> "FlightTechnicalError":
        """Draw amplitude, bias and the sines, in that order, from `rng` (fixed order: reproducible by seed)."""
        sigma = float(rng.uniform(*sigma_range_m))
        bias = float(np.clip(rng.standard_normal(), -BIAS_CLIP, BIAS_CLIP))
        periods = rng.uniform(period_range_s[0], period_range_s[1], size=COMPONENTS)
        phases = rng.uniform(0.0, 2.0 * np.pi, size=COMPONENTS)
        return cls(sigma, float(floor_m), float(bias_share), bias, 1.0 / periods, phases)

    def sigma_m(self, distance_m: np.ndarray) -> np.ndarray:
        """One-sigma amplitude at `distance_m` from the threshold (>= floor, ~ proportional to distance far out)."""
        scaled = self.sigma_10nm_m * np.asarray(distance_m, dtype=np.float64) / (REFERENCE_NM * METRES_PER_NM)
        return np.sqrt(self.floor_m**2 + scaled**2)

    def unit(self, t_s: np.ndarray) -> np.ndarray:
        """The dimensionless error: bias part plus the unit-variance varying part."""
        t = np.asarray(t_s, dtype=np.float64)[..., None]
        varying = math.sqrt(2.0 / COMPONENTS) * np.sin(2.0 * np.pi * self.frequencies_hz * t + self.phases_rad).sum(axis=-1)
        return math.sqrt(self.bias_share) * self.bias + math.sqrt(1.0 - self.bias_share) * varying

    def at(self, t_s: np.ndarray, distance_m: np.ndarray) -> np.ndarray:
        """FTE in metres at times `t_s` with the aircraft `distance_m` from the threshold (same shapes)."""
        return self.sigma_m(distance_m) * self.unit(t_s)

    @property
    def bound(self) -> float:
        """The largest |unit| any draw can reach, so |fte| <= bound * sigma(d) always."""
        return math.sqrt(self.bias_share) * BIAS_CLIP + math.sqrt(1.0 - self.bias_share) * math.sqrt(2.0 * COMPONENTS)
