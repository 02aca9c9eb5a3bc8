"""Classical baselines on the same boxes the learned model sees: multi-view least squares and monocular ranging.

Both find the runway-frame position p = (along, cross, up) whose projected aircraft shape best explains the detected
boxes, by weighted least squares (Levenberg-Marquardt, vectorised over frames; 3 unknowns):

    minimise  sum over detecting cameras c of  ((x_c - x_c(p)) / s_xy)^2 + ((y_c - y_c(p)) / s_xy)^2
                                               + ((w_c - w_c(p)) / s_w)^2

with s_xy and s_w = size_sigma_px + size_sigma_frac * w_c from the detector noise model, so the solution is the
maximum-likelihood position under that model. x_c(p), w_c(p) come from `BoxProjector` (the simulator's shape through
the camera descriptors) with an ASSUMED attitude: track = runway course, wings level, pitch = angle of attack minus
glide slope. The box height is not used by default: it depends mostly on pitch, which the baseline does not know.

- geometric multi-view: all cameras that detected the aircraft (bearings from every camera + wingspan ranging);
- monocular: one camera alone (bearing + wingspan ranging: 3 equations, 3 unknowns);
- geometric + profile prior: multi-view plus the pseudo-measurement up = profile(along) +- sigma (the runway's
  nominal vertical profile): the classical estimator that knows what a model trained on such approaches learns.

The descriptors are the baselines' only calibration, so a wrong descriptor (robustness run) biases them; that is the
point of the comparison with the learned model, which never reads a descriptor.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.camera.box_projection import Attitude, BoxProjector, ProjectedBoxes
from towerkit.geo import enu_to_geodetic
from towerkit.detect.noise import NoiseConfig


class LeastSquaresConfig(BaseModel):
    """Solver settings of the geometric baselines."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    iterations: Annotated[int, Field(ge=1, le=100)] = 8
    #: Iterations whose trial step is scored with a full projection (new extreme points); later, small steps reuse
    #: the current extreme points (4x cheaper), and one full projection at the end scores the result.
    full_iterations: Annotated[int, Field(ge=0, le=100)] = 3
    initial_damping: Annotated[float, Field(gt=0.0)] = 1e-3
    use_box_height: bool = False
    #: None: the aircraft type's approach angle of attack minus the glide slope (about +2.5 deg for a B738).
    assumed_pitch_deg: float | None = None
    #: Range guesses refined by this many width-ratio steps before least squares (range ~ 1 / width).
    ranging_steps: Annotated[int, Field(ge=1, le=10)] = 3


@dataclass(frozen=True)
class LeastSquaresEstimate:
    """runway_m (S, 3) (NaN where no camera detected or the solve failed), cost (S,) final chi-square,
    cameras_used (S,) number of cameras in the fit."""

    runway_m: np.ndarray
    cost: np.ndarray
    cameras_used: np.ndarray


def assumed_attitude(n: int, course_deg: float, pitch_deg: float) -> Attitude:
    """The baselines' attitude: along the runway course, wings level, a fixed small pitch."""
    return Attitude.constant(n, course_deg, pitch_deg, 0.0)


def residual_sigmas(boxes_px: np.ndarray, noise: NoiseConfig) -> np.ndarray:
    """(S, N, 4) one-sigma of each box component under the noise model (sizes scale with the observed size)."""
    b = np.asarray(boxes_px, np.float64)
    sigma = np.empty_like(b)
    sigma[..., 0:2] = max(noise.centre_sigma_px, 1e-6)
    sigma[..., 2:4] = noise.size_sigma_px + noise.size_sigma_frac * np.abs(b[..., 2:4])
    return np.maximum(sigma, 1e-6)


def ranging_guess(
    projector: BoxProjector, boxes_px: np.ndarray, slot: int, attitude: Attitude, steps: int = 3
) -> np.ndarray:
    """Monocular starting point (S, 3) in the runway frame: along the ray through the box centre of camera `slot`,
    at the range where the shape's projected width equals the observed width (width ~ 1 / range, refined)."""
    camera = projector.cameras[slot]
    b = np.asarray(boxes_px, np.float64)[:, slot]
    n = b.shape[0]
    ok = np.isfinite(b).all(axis=1) & (b[:, 2] > 0)
    x = np.where(ok, b[:, 0], camera.camera_matrix[0, 2])
    y = np.where(ok, b[:, 1], camera.camera_matrix[1, 2])
    w = np.where(ok, b[:, 2], 1.0)
    rays = camera.pixel_to_ray_enu(x, y)
    range_m = np.full(n, 5000.0)
    point = np.zeros((n, 3))
    for _ in range(steps):
        enu = rays * range_m[:, None]
        lat, lon, h = enu_to_geodetic(enu[:, 0], enu[:, 1], enu[:, 2], camera.origin)
        point = np.stack(projector.frame.geodetic_to_runway(lat, lon, h), axis=1)
        projected_w = projector.project(point, attitude, slots=[slot]).boxes[:, slot, 2]
        scale = np.where(np.isfinite(projected_w) & (projected_w > 0), projected_w / w, 1.0)
        range_m = np.clip(range_m * scale, 50.0, 200_000.0)
    enu = rays * range_m[:, None]
    lat, lon, h = enu_to_geodetic(enu[:, 0], enu[:, 1], enu[:, 2], camera.origin)
    point = np.stack(projector.frame.geodetic_to_runway(lat, lon, h), axis=1)
    return np.where(ok[:, None], point, np.nan)


def _chi2(predicted: np.ndarray, observed: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """(S,) weighted squared residual; +inf where a used component could not be predicted (behind a camera)."""
    r = (observed - predicted) * weight
    used = weight > 0
    bad = (used & ~np.isfinite(r)).any(axis=(1, 2))
    return np.where(bad, np.inf, np.nansum(np.where(used, r * r, 0.0), axis=(1, 2)))


@dataclass(frozen=True)
class ProfilePrior:
    """A pseudo-measurement up - profile(along) = 0 +- sigma_m: the nominal vertical profile as prior knowledge."""

    up_m: Callable[[np.ndarray], np.ndarray]
    sigma_m: float

    def terms(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Weighted residual (S,) and its derivative w.r.t. p (S, 3), same conventions as the box terms."""
        along = p[:, 0]
        slope = self.up_m(along + 0.5) - self.up_m(along - 0.5)
        residual = (self.up_m(along) - p[:, 2]) / self.sigma_m  # observed 0 minus predicted (up - profile)
        jac = np.stack([-slope, np.zeros_like(slope), np.ones_like(slope)], axis=1) / self.sigma_m
        return residual, jac


def least_squares_position(
    projector: BoxProjector,
    boxes_px: np.ndarray,
    detected: np.ndarray,
    noise: NoiseConfig,
    attitude: Attitude,
    config: LeastSquaresConfig = LeastSquaresConfig(),
    slots: Sequence[int] | None = None,
    prior: ProfilePrior | None = None,
) -> LeastSquaresEstimate:
    """Weighted least-squares position from the boxes of the cameras in `slots` (default: all) that detected,
    plus the profile prior when given (maximum a posteriori under it).

    Without a prior the start is the monocular ranging solution of the camera with the widest box. With one, the
    start is the solution without it: restricted to the profile surface the cost can have local minima (the
    fillet where the level segment meets the glide path), which a start from a 10 % ranging guess can fall into.
    boxes_px (S, N, 4) and detected (S, N) are in `projector.cameras` order; inputs are not modified.
    """
    boxes = np.asarray(boxes_px, np.float64)
    n, n_slots = boxes.shape[0], boxes.shape[1]
    used = np.asarray(detected, bool).copy()
    if slots is not None:
        chosen = np.zeros(n_slots, dtype=bool)
        chosen[list(slots)] = True
        used &= chosen[None, :]
    components = np.array([1.0, 1.0, 1.0, 1.0 if config.use_box_height else 0.0])
    weight = np.where(used[..., None], components / residual_sigmas(boxes, noise), 0.0)
    observed = np.where(used[..., None], boxes, 0.0)
    if prior is not None:
        p = least_squares_position(projector, boxes, used, noise, attitude, config).runway_m
    else:
        widths = np.where(used, np.nan_to_num(boxes[..., 2], nan=-1.0), -1.0)
        best = widths.argmax(axis=1)
        p = np.full((n, 3), np.nan)
        for slot in range(n_slots):
            rows = (best == slot) & used[:, slot]
            if rows.any():
                p[rows] = ranging_guess(projector, boxes[rows], slot, attitude.take(rows), config.ranging_steps)
    solvable = used.any(axis=1) & np.isfinite(p).all(axis=1)
    p = np.where(solvable[:, None], p, 0.0)
    def total(boxes: np.ndarray, at: np.ndarray) -> np.ndarray:
        cost = _chi2(boxes, observed, weight)
        return cost if prior is None else cost + prior.terms(at)[0] ** 2

    current = projector.project(p, attitude)
    cost = total(current.boxes, p)
    damping = np.full(n, config.initial_damping)
    for iteration in range(config.iterations):
        jac = projector.jacobian(p, attitude, at=current, central=False)  # (S, N, 4, 3)
        jw = np.nan_to_num(jac * weight[..., None])
        residual = np.nan_to_num((observed - current.boxes) * weight)
        a = np.einsum("snki,snkj->sij", jw, jw)
        g = np.einsum("snki,snk->si", jw, residual)
        if prior is not None:
            r_prior, j_prior = prior.terms(p)
            a = a + j_prior[:, :, None] * j_prior[:, None, :]
            g = g + j_prior * r_prior[:, None]
        diag = np.einsum("sii->si", a)
        lhs = a + (damping[:, None] * np.maximum(diag, 1e-12))[:, :, None] * np.eye(3)
        step = np.linalg.solve(lhs + 1e-12 * np.eye(3), g[:, :, None])[:, :, 0]
        trial_p = p + np.where(solvable[:, None], step, 0.0)
        if iteration < config.full_iterations:
            trial = projector.project(trial_p, attitude)
        else:
            trial = projector.project(trial_p, attitude, current.extremes, current.rotations)
        trial_cost = total(trial.boxes, trial_p)
        better = trial_cost < cost
        p = np.where(better[:, None], trial_p, p)
        cost = np.where(better, trial_cost, cost)
        current = _merge(current, trial, better)
        damping = np.clip(np.where(better, damping / 3.0, damping * 4.0), 1e-9, 1e9)
    if config.iterations > config.full_iterations:
        cost = total(projector.project(p, attitude).boxes, p)
    p = np.where(solvable[:, None], p, np.nan)
    return LeastSquaresEstimate(p, np.where(solvable, cost, np.nan), used.sum(axis=1))


def _merge(old: ProjectedBoxes, new: ProjectedBoxes, take_new: np.ndarray) -> ProjectedBoxes:
    """Per-frame choice between two projections (the accepted LM trial replaces the current one)."""
    pick = take_new[:, None, None]
    return ProjectedBoxes(
        boxes=np.where(pick, new.boxes, old.boxes),
        in_front=np.where(take_new[:, None], new.in_front, old.in_front),
        extremes=np.where(pick, new.extremes, old.extremes),
        rotations=np.where(take_new[:, None, None, None], new.rotations, old.rotations),
    )
