"""The Cramer-Rao bound when the aircraft's size is unknown (issue 17 item 4: a mixed fleet without the type input).

The per-frame bound (towerkit.evaluate.bound) knows the aircraft's shape and size. Without the type, the size is a
nuisance parameter: add lambda = log of a uniform scale of the true hull (span, length and height scale together:
the shape is still known, so this is a lower bound for an estimator that knows neither) to the unknowns
theta = (along, cross, up, lambda). Its Fisher information per frame is

    F4 = sum_c J4_c^T Sigma_c^-1 J4_c,      J4_c = [d b_c / d position, d b_c / d lambda]   (4 x 4)

and the position block of the bound is the inverse of the Schur complement

    F_eff = F_pp - F_pl (F_ll + P)^-1 F_lp,       P = 1 / sigma_lambda^2 (the size prior's information, 0: none),

which is never more informative than F_pp (the bound with the size known is a lower bound of this one). With
one camera and no prior, F_eff is singular: scaling the scene about the camera centre leaves the image unchanged
(range and size are one unknown), so the range is unbounded; the per-frame summary counts such frames apart
(`unbounded_share`). With the fleet mix's prior (sigma_lambda = the log-span spread of the types flown,
towerkit.sim.flight.fleet.fleet_size_spread, as train/fit.py derives it) a one-camera frame's range is known to
about sigma_lambda of the range.

Over time the size is one constant for the whole approach: the posterior bound (towerkit.evaluate.posterior_bound)
with lambda as a seventh state (position, velocity, lambda), constant with a tiny process noise,
its prior information P at the first frame, and each frame's full F4 (`posterior_covariance_with_size`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from towerkit.camera.box_projection import Attitude, BoxProjector
from towerkit.detect.noise import NoiseConfig
from towerkit.evaluate.bound import (BoundBin, FrameBound, _inverse, _padded, expected_norm, measurement_sigmas,
                                    summarise_bound)
from towerkit.evaluate.posterior_bound import _inverse_spd
from towerkit.evaluate.stats import BIN_EDGES_NM, bin_labels, distance_bin_index
from towerkit.track.kalman import motion_model

if TYPE_CHECKING:
    from towerkit.evaluate.samples import EvalSet

#: Central-difference step of the log size scale (1 %: the box size is linear in the scale; far above float noise).
SCALE_STEP = 0.01
#: Random-walk density (1/s) of the log size over time: a constant; only keeps the recursion well conditioned.
SIZE_PSD = 1e-9
#: A frame whose Schur complement has a condition number above this has a direction without information
#: (one camera, no size prior: range and size are one unknown).
UNBOUNDED_CONDITION = 1e10


def size_jacobian(projector: BoxProjector, runway_m: np.ndarray, attitude: Attitude,
                  step: float = SCALE_STEP) -> np.ndarray:
    """d(box)/d(log scale of the hull): (S, N, 4) px, central differences through the projection of the scaled hull."""
    plus = replace(projector, points_body=projector.points_body * np.exp(step)).boxes(runway_m, attitude)
    minus = replace(projector, points_body=projector.points_body * np.exp(-step)).boxes(runway_m, attitude)
    return (plus - minus) / (2.0 * step)


def full_information(position_jacobian: np.ndarray, scale_jacobian: np.ndarray, sigmas: np.ndarray,
                     detected: np.ndarray) -> np.ndarray:
    """(S, N, 4, 3) position and (S, N, 4) size Jacobians -> (S, 4, 4) Fisher information of (along, cross, up,
    log scale)."""
    from towerkit.evaluate.bound import fisher_information

    jac = np.concatenate([position_jacobian, scale_jacobian[..., None]], axis=-1)
    return fisher_information(jac, sigmas, detected)


def schur_position_information(information: np.ndarray, prior_information: float = 0.0) -> np.ndarray:
    """(S, 4, 4) information of (position, nuisance) -> (S, 3, 3) effective information of the position with the
    nuisance unknown (prior information `prior_information` on it): F_pp - F_pl (F_ll + P)^-1 F_lp. A frame
    without any information on the nuisance (F_ll + P = 0) keeps F_pp (then F_pl is 0 too)."""
    f = np.asarray(information, np.float64)
    f_pp, f_pl, f_ll = f[:, :3, :3], f[:, :3, 3], f[:, 3, 3] + float(prior_information)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_ll = np.where(f_ll > 0.0, 1.0 / f_ll, 0.0)
    return f_pp - inv_ll[:, None, None] * np.einsum("si,sj->sij", f_pl, f_pl)


@dataclass(frozen=True)
class SizeBound:
    """The per-frame bounds of one test set: size known, size unknown without a prior, and with the fleet prior;
    `information4` (S, 4, 4) for the bound over time; `unbounded_no_prior` (S,) frames whose range is unbounded
    without a size prior (one camera)."""

    known: FrameBound
    no_prior: FrameBound
    fleet_prior: FrameBound
    information4: np.ndarray
    unbounded_no_prior: np.ndarray
    prior_sigma: float


def _frame_bound(information: np.ndarray, profile_slope: np.ndarray | None) -> tuple[FrameBound, np.ndarray]:
    """FrameBound from a (S, 3, 3) effective information (on-profile variant by the same chain rule as
    bound.cramer_rao_bound: along + slope x up), and the frames with a direction without information."""
    f = np.asarray(information, np.float64)
    slope = np.zeros(len(f)) if profile_slope is None else np.asarray(profile_slope, np.float64)
    t = np.zeros((len(f), 3, 2))
    t[:, 0, 0], t[:, 2, 0], t[:, 1, 1] = 1.0, slope, 1.0
    constrained = np.einsum("sia,sij,sjb->sab", t, f, t)
    on_path = constrained[:, 0, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        path_var = np.where(on_path > 0.0, 1.0 / on_path, np.nan)
        cond = np.linalg.cond(f)
    unbounded = ~(np.isfinite(cond) & (cond < UNBOUNDED_CONDITION)) & (np.abs(f).sum(axis=(1, 2)) > 0.0)
    cov = _inverse(f)
    cov[unbounded] = np.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        cond2 = np.linalg.cond(constrained)
    unbounded2 = ~(np.isfinite(cond2) & (cond2 < UNBOUNDED_CONDITION)) & (np.abs(constrained).sum(axis=(1, 2)) > 0.0)
    profile = _padded(_inverse(constrained))
    profile[unbounded2] = np.inf
    path_var = np.where(unbounded & (path_var > 1e12), np.inf, path_var)
    return FrameBound(cov, profile, path_var, f), unbounded


def size_bound(projector: BoxProjector, runway_m: np.ndarray, attitude: Attitude, true_boxes_px: np.ndarray,
               detected: np.ndarray, noise: NoiseConfig, prior_sigma: float,
               profile_slope: np.ndarray | None = None) -> SizeBound:
    """The three per-frame bounds at the true positions and attitudes (the projector carries the TRUE type's hull)."""
    jac = projector.jacobian(runway_m, attitude)
    scale = size_jacobian(projector, runway_m, attitude)
    sigmas = measurement_sigmas(true_boxes_px, noise)
    info4 = full_information(jac, scale, sigmas, detected)
    known, _ = _frame_bound(info4[:, :3, :3], profile_slope)
    no_prior, unbounded = _frame_bound(schur_position_information(info4), profile_slope)
    prior = 1.0 / prior_sigma**2 if prior_sigma > 0.0 else 0.0
    fleet, _ = _frame_bound(schur_position_information(info4, prior), profile_slope)
    return SizeBound(known, no_prior, fleet, info4, unbounded, float(prior_sigma))


def posterior_covariance_with_size(t_s: np.ndarray, scenario_id: np.ndarray, information4: np.ndarray,
                                   process_psd: Sequence[float], initial_velocity_sigma_mps: Sequence[float],
                                   prior_sigma: float | None, size_psd: float = SIZE_PSD) -> np.ndarray:
    """(S, 3, 3) position block of the posterior bound over each approach with state (position, velocity, log size):
    constant-velocity motion as towerkit.evaluate.posterior_bound, the log size constant (random walk `size_psd`),
    its prior information 1 / prior_sigma^2 at the first frame (None: the size is known, the bound of
    posterior_bound.posterior_covariance)."""
    info = np.nan_to_num(np.asarray(information4, np.float64))
    out = np.full((len(info), 3, 3), np.nan)
    known = prior_sigma is None
    n = 6 if known else 7
    h = np.zeros((4, n))
    h[:3, :3] = np.eye(3)
    if not known:
        h[3, 6] = 1.0
    velocity_info = np.diag(1.0 / np.square(np.asarray(initial_velocity_sigma_mps, np.float64)))
    for scenario in dict.fromkeys(np.asarray(scenario_id).tolist()):
        rows = np.flatnonzero(scenario_id == scenario)
        rows = rows[np.argsort(t_s[rows], kind="stable")]
        j = np.zeros((n, n))
        j[3:6, 3:6] = velocity_info
        if not known:
            j[6, 6] = 1.0 / prior_sigma**2 if prior_sigma and prior_sigma > 0.0 else 0.0
        previous_t = None
        for row in rows:
            if previous_t is not None:
                dt = float(t_s[row]) - previous_t
                a6, q6 = motion_model(dt, 2, process_psd)
                a, q = np.eye(n), np.zeros((n, n))
                a[:6, :6], q[:6, :6] = a6, q6
                if not known:
                    q[6, 6] = size_psd * dt
                j = _inverse_spd(q + a @ _inverse_spd(j) @ a.T)
            f = info[row] if not known else info[row][:3, :3]
            j = j + h[: f.shape[0]].T @ f @ h[: f.shape[0]]
            previous_t = float(t_s[row])
            out[row] = _inverse_spd(j)[:3, :3]
    return out


def posterior_bins_with_size(size: SizeBound, t_s: np.ndarray, scenario_id: np.ndarray, dtt_nm: np.ndarray,
                             process_psd: Sequence[float], initial_velocity_sigma_mps: Sequence[float],
                             prior_sigma: float | None) -> tuple[BoundBin, ...]:
    covariance = posterior_covariance_with_size(t_s, scenario_id, size.information4, process_psd,
                                                initial_velocity_sigma_mps, prior_sigma)
    nan = np.full_like(covariance, np.nan)
    return summarise_bound(FrameBound(covariance, nan, np.full(len(covariance), np.nan)), dtt_nm)


def _per_frame_expected(bound: FrameBound, variant: str) -> tuple[np.ndarray, np.ndarray]:
    """(E|e| per frame (NaN where undefined), unbounded per frame) of the bound's `variant`: "free" (3-D), "profile"
    (up = profile(along)) or "path" (on the profile and the centreline: along only)."""
    if variant == "path":
        var = bound.along_var_path_m2
        unbounded = np.isinf(var) | (np.isnan(var) & np.isinf(bound.covariance_m2[:, 0, 0]))
        with np.errstate(invalid="ignore"):
            return np.sqrt(2.0 / np.pi * var), unbounded
    cov = bound.covariance_m2 if variant == "free" else bound.covariance_profile_m2
    unbounded = np.isinf(cov[:, 0, 0])
    finite = np.isfinite(cov[:, 0, 0])
    e = np.full(len(cov), np.nan)
    e[finite] = expected_norm(cov[finite, 0, 0], cov[finite, 1, 1], cov[finite, 0, 1])
    return e, unbounded


def expected_error_bins(bound: FrameBound, dtt_nm: np.ndarray, n_cameras: np.ndarray | None = None,
                        variant: str = "free", edges_nm: Sequence[float] = BIN_EDGES_NM,
                        ) -> dict[str, dict[str, float | None]]:
    """Bin label -> mean E|e| of an efficient estimator over the bin's frames (`mean_m`: inf when a frame is
    unbounded), over its bounded frames (`bounded_mean_m`), over the frames both cameras detected
    (`two_cameras_mean_m`), and the share of unbounded frames. `variant`: see _per_frame_expected."""
    index = distance_bin_index(dtt_nm, edges_nm)
    e, unbounded = _per_frame_expected(bound, variant)
    finite = np.isfinite(e)
    out: dict[str, dict[str, float | None]] = {}
    for k, label in enumerate(bin_labels(edges_nm)):
        rows = index == k
        ok = rows & finite
        two = ok if n_cameras is None else ok & (n_cameras >= 2)
        n = int((rows & (finite | unbounded)).sum())
        out[label] = {
            "mean_m": None if n == 0 else (float("inf") if (rows & unbounded).any() else float(e[ok].mean())),
            "bounded_mean_m": float(e[ok].mean()) if ok.any() else None,
            "two_cameras_mean_m": float(e[two].mean()) if two.any() else None,
            "unbounded_share": float((rows & unbounded).sum() / max(n, 1)),
        }
    return out


def fleet_size_prior(counts: Mapping[str, int]) -> tuple[float, float]:
    """(mean, standard deviation) of log(span / m) over the types flown, weighted by their number of approaches:
    the size prior of a track told nothing about the type (the spread is train/fit.py's fleet_size_spread)."""
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.sim.flight.fleet import fleet_size_spread

    codes = [c for c, n in counts.items() if n > 0]
    if not codes:
        raise ValueError("no aircraft type flown")
    weights = np.array([counts[c] for c in codes], np.float64)
    mean = float(np.average(np.log([aircraft_type(c).span_m for c in codes]), weights=weights))
    return mean, fleet_size_spread(counts)


def fleet_span_height_prior(counts: Mapping[str, int]) -> tuple[float, float, float, float, float]:
    """(mean log span, its sigma, mean log height, its sigma, their correlation) over the types flown, weighted by
    their number of approaches: the joint size prior of the box EKF's "span-height" size state."""
    from towerkit.sim.flight.aircraft import aircraft_type

    codes = [c for c, n in counts.items() if n > 0]
    if not codes:
        raise ValueError("no aircraft type flown")
    w = np.array([counts[c] for c in codes], np.float64)
    span = np.log([aircraft_type(c).span_m for c in codes])
    height = np.log([aircraft_type(c).height_m for c in codes])
    ms, mh = float(np.average(span, weights=w)), float(np.average(height, weights=w))
    ss = float(np.sqrt(np.average((span - ms) ** 2, weights=w)))
    sh = float(np.sqrt(np.average((height - mh) ** 2, weights=w)))
    rho = float(np.average((span - ms) * (height - mh), weights=w) / (ss * sh)) if ss > 0 and sh > 0 else 0.0
    return ms, ss, mh, sh, float(np.clip(rho, -0.999, 0.999))


__all__ = ["SizeBound", "expected_error_bins", "fleet_size_prior", "fleet_span_height_prior", "full_information", "posterior_bins_with_size",
           "posterior_covariance_with_size", "schur_position_information", "size_bound", "size_jacobian", "type_bound_bins"]


def type_bound_bins(size: SizeBound, samples: "EvalSet", process_psd: Sequence[float],
                    initial_velocity_sigma_mps: Sequence[float]) -> dict[str, dict[str, float | None]]:
    """Bin label -> the fleet report's bound fields of one type's test frames (mean error of an efficient estimator,
    m): `known_m`, `no_prior_m` (None when a frame is unbounded: one camera, size unknown), `no_prior_unbounded_share`,
    `no_prior_two_cameras_m`, `fleet_prior_m`, the same on the nominal profile (`known_profile_m`,
    `fleet_prior_profile_m`), and over time (posterior bound with `process_psd`): `posterior_known_m`,
    `posterior_fleet_prior_m`."""
    dtt, n_cam = samples.dtt_nm, samples.n_cameras
    known = expected_error_bins(size.known, dtt, n_cam)
    none = expected_error_bins(size.no_prior, dtt, n_cam)
    fleet = expected_error_bins(size.fleet_prior, dtt, n_cam)
    known_profile = expected_error_bins(size.known, dtt, n_cam, "profile")
    fleet_profile = expected_error_bins(size.fleet_prior, dtt, n_cam, "profile")
    out: dict[str, dict[str, float | None]] = {label: {} for label in known}
    if samples.t_s is not None:
        over = {name: {b.label: b.expected_euclidean_m for b in posterior_bins_with_size(
            size, samples.t_s, samples.scenario_id, dtt, process_psd, initial_velocity_sigma_mps, sigma)}
            for name, sigma in (("known", None), ("fleet_prior", size.prior_sigma))}
    else:
        over = {"known": {}, "fleet_prior": {}}

    def finite(value: float | None) -> float | None:
        return None if value is None or not np.isfinite(value) else float(value)

    for label in out:
        out[label] = {
            "known_m": finite(known[label]["mean_m"]),
            "no_prior_m": finite(none[label]["mean_m"]),
            "no_prior_unbounded_share": none[label]["unbounded_share"],
            "no_prior_two_cameras_m": finite(none[label]["two_cameras_mean_m"]),
            "fleet_prior_m": finite(fleet[label]["mean_m"]),
            "known_profile_m": finite(known_profile[label]["mean_m"]),
            "fleet_prior_profile_m": finite(fleet_profile[label]["mean_m"]),
            "posterior_known_m": finite(over["known"].get(label)),
            "posterior_fleet_prior_m": finite(over["fleet_prior"].get(label)),
        }
    return out
