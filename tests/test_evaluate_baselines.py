"""The forward model and the geometric baselines: same boxes as the simulator, exact recovery from noiseless boxes,
maximum-likelihood efficiency under the noise model."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from towerkit.evaluate.baselines import LeastSquaresConfig, assumed_attitude, least_squares_position, ranging_guess
from towerkit.evaluate.bound import cramer_rao_bound
from towerkit.camera.box_projection import Attitude, camera_to_pixel
from towerkit.sim.flight.aircraft import aircraft_type
from towerkit.detect.noise import DetectorNoise, NoiseConfig
from towerkit.sim.observation.observe import observe_boxes

from .evaluate_helpers import camera_models, eval_set, projector, trajectory, true_attitude, wsss_geometry


def test_numpy_projection_equals_cv2_project_points_with_distortion():
    rng = np.random.default_rng(0)
    points = rng.normal(0.0, 1.0, (500, 3)) * [0.4, 0.3, 0.0] + [0.0, 0.0, 1.0]
    matrix = np.array([[4000.0, 0.0, 951.3], [0.0, 4100.0, 533.8], [0.0, 0.0, 1.0]])
    for distortion in (np.zeros(5), np.array([-0.12, 0.05, 0.001, -0.0015, 0.01])):
        expected, _ = cv2.projectPoints(points.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), matrix, distortion)
        u, v = camera_to_pixel(points[:, 0], points[:, 1], points[:, 2], matrix, distortion)
        assert np.abs(np.stack([u, v], 1) - expected.reshape(-1, 2)).max() < 1e-6


def test_projector_reproduces_the_simulators_true_boxes():
    t = trajectory(3)
    p = projector()
    boxes = p.boxes(np.stack([t.along_m, t.cross_m, t.up_m], 1), Attitude(t.heading_deg, t.pitch_deg, t.bank_deg))
    for j, model in enumerate(camera_models()):
        expected, _ = observe_boxes(t, model, aircraft_type("B738"))
        assert np.nanmax(np.abs(boxes[:, j] - expected)) < 1e-5
        assert np.array_equal(np.isnan(boxes[:, j]), np.isnan(expected))


def test_cheap_projection_from_extreme_points_equals_the_full_one_nearby():
    t = trajectory(3)
    p = projector()
    pos = np.stack([t.along_m, t.cross_m, t.up_m], 1)
    att = Attitude(t.heading_deg, t.pitch_deg, t.bank_deg)
    at = p.project(pos, att)
    moved = pos + [3.0, -0.5, 0.5]
    cheap = p.project(moved, att, at.extremes, at.rotations).boxes
    assert np.nanmax(np.abs(cheap - p.project(moved, att).boxes)) < 1e-3


def test_geometric_baseline_recovers_the_truth_from_noiseless_boxes():
    samples = eval_set(seeds=(1, 2), noise=None).with_any_detection()
    p = projector()
    boxes_before = samples.boxes_px.copy()
    estimate = least_squares_position(p, samples.boxes_px, samples.detected, NoiseConfig(), true_attitude(samples))
    assert np.array_equal(samples.boxes_px, boxes_before, equal_nan=True)
    assert np.nanmax(np.abs(estimate.runway_m - samples.runway_m)) < 0.01
    assert estimate.cameras_used.tolist() == samples.n_cameras.tolist()
    for slot in range(2):
        seen = samples.detected[:, slot]
        mono = least_squares_position(p, samples.boxes_px, samples.detected, NoiseConfig(), true_attitude(samples),
                                      slots=[slot])
        assert np.abs(mono.runway_m[seen] - samples.runway_m[seen]).max() < 0.01
        assert np.isnan(mono.runway_m[~seen]).all()


def test_assumed_attitude_costs_little_on_noiseless_boxes():
    """Track = course, wings level, fixed pitch: the real attitude differs by degrees only in the localizer capture."""
    samples = eval_set(seeds=(1, 2), noise=None).with_any_detection()
    g = wsss_geometry()
    attitude = assumed_attitude(len(samples), g.frame.runway.course_deg, g.assumed_pitch_deg)
    estimate = least_squares_position(g.projector(), samples.boxes_px, samples.detected, NoiseConfig(), attitude)
    error = np.linalg.norm(estimate.runway_m - samples.runway_m, axis=1)
    steady = samples.dtt_nm < 7.0  # after the localizer capture
    assert np.median(error[steady]) < 0.5
    assert np.percentile(error, 99) < 0.02 * samples.dtt_nm.max() * 1852  # far below the noisy errors (~1-2 %)


def test_ranging_guess_is_near_the_truth():
    samples = eval_set(seeds=(1,), noise=None).with_any_detection()
    p = projector()
    seen = samples.detected[:, 0]
    guess = ranging_guess(p, samples.boxes_px[seen], 0, true_attitude(samples).take(seen))
    relative = np.linalg.norm(guess - samples.runway_m[seen], axis=1) / (samples.dtt_nm[seen] * 1852)
    assert np.percentile(relative, 95) < 0.02


def test_least_squares_is_efficient_at_the_cramer_rao_bound():
    """Monte Carlo at one frame: the weighted least-squares errors have the covariance the bound predicts."""
    t = trajectory(1)
    i = int(np.argmin(np.abs(t.dtt_nm - 6.0)))
    n = 400
    pos = np.repeat([[t.along_m[i], t.cross_m[i], t.up_m[i]]], n, axis=0)
    att = Attitude.constant(n, t.heading_deg[i], t.pitch_deg[i], t.bank_deg[i])
    p = projector()
    true = p.boxes(pos, att)
    noise = NoiseConfig(miss_prob_large=0.0, miss_prob_small=0.0)
    rng = np.random.default_rng(5)
    noisy = np.stack([DetectorNoise(noise).observe(true[:, j], np.ones(n, bool), (1920, 1080), rng)[1] for j in range(2)], 1)
    config = LeastSquaresConfig(use_box_height=True)
    estimate = least_squares_position(p, noisy, np.ones((n, 2), bool), noise, att, config)
    error = estimate.runway_m - pos
    bound = cramer_rao_bound(p, pos[:1], att.take(slice(0, 1)), true[:1], np.ones((1, 2), bool), noise)
    predicted = np.sqrt(np.diag(bound.covariance_m2[0]))
    measured = error.std(axis=0, ddof=1)
    assert measured == pytest.approx(predicted, rel=0.15)  # 400 draws: ~3.5 % sampling error per sigma
    assert (np.abs(error.mean(axis=0)) < 4 * predicted / np.sqrt(n)).all()  # no bias beyond sampling error


def test_profile_prior_sharpens_range_in_the_level_segment():
    """Far out the aircraft flies level at the fix altitude: knowing the height turns elevation into range."""
    from towerkit.evaluate.baselines import ProfilePrior

    g = wsss_geometry()
    p = g.projector()
    n = 300
    along = float(g.frame.along_for_touchdown_distance_m(9.0))
    pos = np.repeat([[along, 0.0, float(g.profile_up_m(np.array([along]))[0])]], n, axis=0)
    att = Attitude.constant(n, g.frame.runway.course_deg, g.assumed_pitch_deg)
    true = p.boxes(pos, att)
    noise = NoiseConfig(miss_prob_large=0.0, miss_prob_small=0.0)
    rng = np.random.default_rng(7)
    noisy = np.stack([DetectorNoise(noise).observe(true[:, j], np.ones(n, bool), (1920, 1080), rng)[1] for j in range(2)], 1)
    seen = np.ones((n, 2), bool)
    plain = least_squares_position(p, noisy, seen, noise, att).runway_m - pos
    prior = ProfilePrior(g.profile_up_m, 1.0)
    with_prior = least_squares_position(p, noisy, seen, noise, att, prior=prior).runway_m - pos
    exact = least_squares_position(p, true, seen, noise, att, prior=prior).runway_m - pos
    assert np.abs(exact).max() < 0.01  # on the profile, noiseless: the prior costs nothing
    assert np.sqrt(np.mean(with_prior[:, 0] ** 2)) < 0.5 * np.sqrt(np.mean(plain[:, 0] ** 2))
    assert np.abs(with_prior[:, 2]).max() < 5.0  # and the height stays on the profile
