"""What a controller reads off a track besides the position: ground speed, time to the threshold, cross-track
deviation from the centreline and, for models that regress height, vertical speed and the glide-path deviation in
feet and in dots, each with its one-sigma from the filter's covariance.

All quantities are functions of the filter's state x (runway frame: along, cross[, up] and their rates), and their
sigmas are the linearised sqrt(J P J^T) with J by central differences of that function (cheap: a few scalar
evaluations), so a new quantity needs only its formula.

Glide path (ICAO Annex 10 Vol. I 3.1.5): the path is a straight line from the glide-path intercept point (GPIP,
TCH / tan(theta) past the threshold) at angle theta; `up` is ellipsoidal height above the threshold, so a point on
the path at horizontal distance d from the GPIP sits at up = d tan(theta) + d^2 / (2 R) (the earth curves away
below a straight beam: 27 m at 10 NM). The angular deviation is the elevation seen from the GPIP minus theta; one
dot of a standard two-dot display is the nominal displacement sensitivity 0.0875 DDM = 0.12 theta (0.36 deg for 3
deg). Deviations are positive above the path.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from towerkit.geo import RunwayFrame

#: Mean earth radius (m) for the curvature term of the glide path (the radius of curvature along any course at
#: these latitudes differs by < 0.5 %, i.e. < 0.15 m at 10 NM).
EARTH_RADIUS_M = 6_371_000.0
FEET_PER_M = 1.0 / 0.3048
KNOTS_PER_MPS = 3600.0 / 1852.0
FPM_PER_MPS = FEET_PER_M * 60.0
#: One dot of glide-path deviation as a fraction of the glide slope angle (0.0875 DDM).
DOT_FRACTION_OF_THETA = 0.12
#: Below this along-track ground speed (m/s) no time to threshold is given (not approaching).
MIN_CLOSING_MPS = 1.0


@dataclass(frozen=True)
class Derived:
    """Derived quantities and their one-sigma (None where undefined: no height, not approaching)."""

    ground_speed_kt: float
    ground_speed_sigma_kt: float
    time_to_threshold_s: float | None
    time_to_threshold_sigma_s: float | None
    cross_track_m: float
    cross_track_sigma_m: float
    vertical_speed_fpm: float | None = None
    vertical_speed_sigma_fpm: float | None = None
    glide_path_deviation_ft: float | None = None
    glide_path_deviation_sigma_ft: float | None = None
    glide_path_deviation_dots: float | None = None
    glide_path_deviation_sigma_dots: float | None = None


def _with_sigma(function: Callable[[np.ndarray], float], x: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """f(x) and its linearised one-sigma under covariance p (central differences, steps scaled to the sigmas)."""
    value = function(x)
    steps = np.maximum(np.sqrt(np.clip(np.diag(p), 0.0, None)) * 1e-3, 1e-6)
    jacobian = np.empty(len(x))
    for i, step in enumerate(steps):
        plus, minus = x.copy(), x.copy()
        plus[i] += step
        minus[i] -= step
        jacobian[i] = (function(plus) - function(minus)) / (2.0 * step)
    return value, float(math.sqrt(max(float(jacobian @ p @ jacobian), 0.0)))


class DerivedQuantities:
    """Derived quantities of one runway's tracks (filter state layout: positions (D), velocities (D), ...)."""

    def __init__(self, frame: RunwayFrame, dims: int) -> None:
        if dims not in (2, 3):
            raise ValueError(f"dims must be 2 (along, cross) or 3 (with up), got {dims}")
        self.dims = dims
        self.gpip_along_m = frame.touchdown_along_m
        self.theta_rad = math.radians(frame.runway.ils.glide_slope_deg)

    def _gpip_distance(self, x: np.ndarray) -> float:
        return math.hypot(self.gpip_along_m - x[0], x[1])

    def glide_path_up_m(self, along_m: float, cross_m: float = 0.0) -> float:
        """Height (m, runway frame) of the nominal glide path at (along, cross), earth curvature included."""
        d = math.hypot(self.gpip_along_m - along_m, cross_m)
        return d * math.tan(self.theta_rad) + d * d / (2.0 * EARTH_RADIUS_M)

    def _glide_path_deviation_m(self, x: np.ndarray) -> float:
        return float(x[2] - self.glide_path_up_m(float(x[0]), float(x[1])))

    def _glide_path_deviation_dots(self, x: np.ndarray) -> float:
        d = self._gpip_distance(x)
        elevation = math.atan2(x[2] - d * d / (2.0 * EARTH_RADIUS_M), d)
        return (elevation - self.theta_rad) / (DOT_FRACTION_OF_THETA * self.theta_rad)

    def of(self, x: np.ndarray, p: np.ndarray) -> Derived:
        """The quantities of one state `x` with covariance `p` (the filter's layout)."""
        d = self.dims
        x = np.asarray(x, np.float64)
        p = np.asarray(p, np.float64)
        gs, gs_sigma = _with_sigma(lambda s: math.hypot(s[d], s[d + 1]) * KNOTS_PER_MPS, x, p)
        cross, cross_sigma = float(x[1]), float(math.sqrt(max(p[1, 1], 0.0)))
        time_to_threshold = time_sigma = None
        if x[0] < 0.0 and x[d] > MIN_CLOSING_MPS:
            time_to_threshold, time_sigma = _with_sigma(lambda s: -s[0] / s[d], x, p)
        if d < 3:
            return Derived(gs, gs_sigma, time_to_threshold, time_sigma, cross, cross_sigma)
        vs, vs_sigma = _with_sigma(lambda s: s[d + 2] * FPM_PER_MPS, x, p)
        dev_m, dev_sigma_m = _with_sigma(self._glide_path_deviation_m, x, p)
        dots, dots_sigma = _with_sigma(self._glide_path_deviation_dots, x, p)
        return Derived(gs, gs_sigma, time_to_threshold, time_sigma, cross, cross_sigma, vs, vs_sigma,
                       dev_m * FEET_PER_M, dev_sigma_m * FEET_PER_M, dots, dots_sigma)
