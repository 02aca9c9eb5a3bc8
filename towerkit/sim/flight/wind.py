"""A constant wind in runway axes, and what it does to an aircraft that holds a guided ground track: it crabs.

Axes are the runway frame's (along = landing direction, cross = to its right). `headwind_mps` > 0 blows against
the landing direction (towards -along); `crosswind_mps` > 0 blows towards +cross (a wind from the left). The speed
schedule is true airspeed V; the ground track chi (radians from the runway course, clockwise / towards +cross
positive) is what guidance holds, so the air heading is chi + crab with

    crab = -asin(w_perp / V),   ground speed = V cos(crab) + w_par,

w_perp / w_par the wind's components across (to the right of) and along the track. On the centreline (chi = 0)
heading = track - asin(crosswind / V) and ground speed = sqrt(V^2 - crosswind^2) - headwind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Wind:
    """Constant wind: headwind and crosswind components in m/s (signs as in the module docstring)."""

    headwind_mps: float = 0.0
    crosswind_mps: float = 0.0

    def components(self, track_rad: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(along-track, right-of-track) wind components for ground tracks `track_rad` from the runway course."""
        c, s = np.cos(track_rad), np.sin(track_rad)
        return -self.headwind_mps * c + self.crosswind_mps * s, self.headwind_mps * s + self.crosswind_mps * c

    def crab_rad(self, airspeed_mps: np.ndarray | float, track_rad: np.ndarray | float) -> np.ndarray:
        """Heading minus track (radians) that holds `track_rad` at `airspeed_mps`."""
        _, across = self.components(track_rad)
        return -np.arcsin(np.clip(across / np.asarray(airspeed_mps, dtype=np.float64), -1.0, 1.0))

    def ground_speed_mps(self, airspeed_mps: float, track_rad: float) -> float:
        """Scalar ground speed along `track_rad` at `airspeed_mps` (plain Python: the integrator calls it each step)."""
        c, s = math.cos(track_rad), math.sin(track_rad)
        along = -self.headwind_mps * c + self.crosswind_mps * s
        across = self.headwind_mps * s + self.crosswind_mps * c
        if abs(across) >= airspeed_mps:
            raise ValueError(f"crosswind {across:.1f} m/s is not below the airspeed {airspeed_mps:.1f} m/s")
        return math.sqrt(airspeed_mps * airspeed_mps - across * across) + along
