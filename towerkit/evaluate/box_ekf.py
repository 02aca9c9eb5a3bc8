"""The "box EKF" method: the coordinated-turn EKF on the boxes (towerkit.track.box_ekf), seeded by the reference
model's per-frame positions, one test approach at a time in time order, scored on the same frames."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from towerkit.evaluate.accuracy import MethodResult, score
from towerkit.evaluate.samples import EvalSet
from towerkit.geo import METRES_PER_NM
from towerkit.track import MeasurementNoise
from towerkit.track.box_ekf import BoxEkf, BoxEkfConfig

if TYPE_CHECKING:
    from towerkit.evaluate.suite import Geometry

BOX_EKF = "box EKF (coordinated turn, seeded by learned)"


def with_size_state(config: BoxEkfConfig, hull_span_m: float, prior_mean_log_span: float,
                    prior_sigma: float) -> BoxEkfConfig:
    """`config` with the size state (issue 17 item 4): the hull of a type whose span is `hull_span_m`, scaled from a
    prior of mean log span `prior_mean_log_span` (log m) and one-sigma `prior_sigma` (the fleet mix's log-span
    mean and spread: towerkit.evaluate.size_bound.fleet_size_prior)."""
    return config.model_copy(update={"size_state": True, "size_prior_log": prior_mean_log_span - math.log(hull_span_m),
                                     "size_prior_sigma": prior_sigma})


def with_span_height_state(config: BoxEkfConfig, hull_span_m: float, hull_height_m: float,
                           prior: tuple[float, float, float, float, float]) -> BoxEkfConfig:
    """`config` with the "span-height" size state: `prior` = (mean log span, sigma, mean log height, sigma,
    correlation) of the fleet (towerkit.evaluate.size_bound.fleet_span_height_prior), relative to the hull's."""
    ms, ss, mh, sh, rho = prior
    return config.model_copy(update={
        "size_state": True, "size_axes": "span-height", "size_prior_log": ms - math.log(hull_span_m),
        "size_prior_sigma": ss, "size_height_prior_log": mh - math.log(hull_height_m), "size_height_prior_sigma": sh,
        "size_prior_correlation": rho})


def box_ekf_positions(geometry: "Geometry", samples: EvalSet, learned: MethodResult, seed_noise: MeasurementNoise,
                      config: BoxEkfConfig = BoxEkfConfig()) -> tuple[np.ndarray, np.ndarray]:
    """(S, 3) positions and (S,) statuses. The seed sigma per frame comes from `seed_noise` (the learned model's
    validation table at its full RMS: a seed must not be trusted more than the model is); a new track starts at
    the nominal profile's height there (the boxes' elevation fixes it within frames)."""
    if samples.t_s is None:
        raise ValueError("the box EKF needs frame times (EvalSet.t_s)")
    if geometry.profile_up_m is None:
        raise ValueError("the box EKF starts a track at the runway's nominal profile height: the geometry has none")
    projector = geometry.projector()
    out = np.full((len(samples), 3), np.nan)
    status = np.full(len(samples), "lost", dtype=object)
    seeds = learned.pred_runway_m
    touchdown = geometry.frame.touchdown_along_m
    for scenario in dict.fromkeys(samples.scenario_id.tolist()):
        ekf = BoxEkf(projector, geometry.frame.runway.course_deg, geometry.assumed_pitch_deg, geometry.noise, config)
        rows = np.flatnonzero(samples.scenario_id == scenario)
        rows = rows[np.argsort(samples.t_s[rows], kind="stable")]
        for row in rows:
            seed = seeds[row, :2]
            along = float(seed[0]) if np.isfinite(seed[0]) else touchdown - 5.0 * METRES_PER_NM
            sigma = seed_noise.sigma_m(abs(touchdown - along) / METRES_PER_NM, 2)
            up = float(geometry.profile_up_m(np.array([along]))[0])
            estimate = ekf.step(float(samples.t_s[row]), samples.boxes_px[row], samples.detected[row], seed, sigma, up)
            out[row], status[row] = estimate.position_m, estimate.status
    return out, status.astype(str)


def box_ekf_result(geometry: "Geometry", samples: EvalSet, learned: MethodResult, seed_noise: MeasurementNoise,
                   config: BoxEkfConfig = BoxEkfConfig(), name: str = BOX_EKF) -> tuple[MethodResult, np.ndarray]:
    positions, status = box_ekf_positions(geometry, samples, learned, seed_noise, config)
    size = "" if not config.size_state else (
        f"; size estimated (log scale of the {geometry.aircraft.code} hull, prior {config.size_prior_log:+.3f} "
        f"+- {config.size_prior_sigma:.3f})" if config.size_axes == "uniform" else
        f"; size estimated (log scales of the {geometry.aircraft.code} hull's span and length, prior "
        f"{config.size_prior_log:+.3f} +- {config.size_prior_sigma:.3f}, and height, prior "
        f"{config.size_height_prior_log:+.3f} +- {config.size_height_prior_sigma:.3f}, correlation "
        f"{config.size_prior_correlation:.3f})")
    description = (f"EKF on every camera's box (centre, width, height) through the camera model and the type's shape{size}, "
                   f"coordinated-turn motion (q V {config.speed_psd:g}, omega {config.turn_psd:g}, vz "
                   f"{config.vertical_psd:g}, position {config.position_psd:g}), started and restarted at the learned "
                   "per-frame estimate")
    return score(name, geometry.frame, samples, positions, description), status

