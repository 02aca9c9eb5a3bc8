"""The per-frame Cramer-Rao bound: scales with the noise, grows with distance, loses information with a camera,
and its summaries and closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from towerkit.evaluate.bound import cramer_rao_bound, expected_norm, fisher_information, measurement_sigmas, summarise_bound
from towerkit.camera.box_projection import Attitude
from towerkit.detect.noise import NoiseConfig

from .evaluate_helpers import projector, wsss_geometry

DISTANCES_NM = np.array([1.0, 2.0, 4.0, 6.0, 8.0, 10.0])


def _nominal_approach(dtt_nm: np.ndarray) -> tuple[np.ndarray, Attitude]:
    """On the centreline and the nominal vertical profile, at the runway course with the approach pitch."""
    g = wsss_geometry()
    along = g.frame.along_for_touchdown_distance_m(dtt_nm)
    up = g.profile_up_m(along)
    pos = np.stack([along, np.zeros_like(along), up], axis=1)
    return pos, Attitude.constant(len(dtt_nm), g.frame.runway.course_deg, g.assumed_pitch_deg)


def _bound(noise: NoiseConfig, detected: np.ndarray | None = None, slope: np.ndarray | None = None):
    pos, att = _nominal_approach(DISTANCES_NM)
    p = projector()
    true = p.boxes(pos, att)
    seen = np.ones((len(pos), 2), bool) if detected is None else detected
    return cramer_rao_bound(p, pos, att, true, seen, noise, slope)


def test_bound_shrinks_as_the_noise_shrinks():
    nominal, half = _bound(NoiseConfig()), _bound(NoiseConfig().scaled(0.5))
    assert (half.horizontal_sigma_m < nominal.horizontal_sigma_m).all()
    # every sigma of the model halves, so the bound halves exactly
    assert half.horizontal_sigma_m == pytest.approx(0.5 * nominal.horizontal_sigma_m, rel=1e-6)
    quarter_centre = _bound(NoiseConfig(centre_sigma_px=0.125))
    assert (quarter_centre.along_sigma_m < nominal.along_sigma_m).all()


def test_bound_grows_with_distance_to_touchdown():
    bound = _bound(NoiseConfig())
    for sigma in (bound.along_sigma_m, bound.cross_sigma_m, bound.horizontal_sigma_m):
        assert (np.diff(sigma) > 0).all(), sigma
    assert (bound.along_sigma_m > 5 * bound.cross_sigma_m).all()  # range is the weak direction


def test_a_missed_detection_removes_information():
    both = _bound(NoiseConfig())
    one = _bound(NoiseConfig(), detected=np.tile([True, False], (len(DISTANCES_NM), 1)))
    assert (one.horizontal_var_m2 > both.horizontal_var_m2).all()
    none = _bound(NoiseConfig(), detected=np.zeros((len(DISTANCES_NM), 2), bool))
    assert np.isnan(none.covariance_m2).all()


def test_on_profile_bound_with_a_level_profile_is_the_height_known_bound():
    pos, att = _nominal_approach(DISTANCES_NM)
    p = projector()
    true = p.boxes(pos, att)
    seen = np.ones((len(pos), 2), bool)
    fisher = fisher_information(p.jacobian(pos, att), measurement_sigmas(true, NoiseConfig()), seen)
    bound = cramer_rao_bound(p, pos, att, true, seen, NoiseConfig(), profile_slope=None)
    expected = np.linalg.inv(fisher[:, :2, :2])
    assert bound.covariance_profile_m2[:, :2, :2] == pytest.approx(expected, rel=1e-9)
    # knowing more never hurts: on the path <= height known <= free 3-D position
    assert (bound.covariance_profile_m2[:, 0, 0] <= bound.covariance_m2[:, 0, 0] * (1 + 1e-12)).all()
    assert bound.along_var_path_m2 == pytest.approx(1.0 / fisher[:, 0, 0], rel=1e-9)
    assert (bound.along_var_path_m2 <= bound.covariance_profile_m2[:, 0, 0] * (1 + 1e-12)).all()


def test_expected_norm_matches_closed_forms_and_monte_carlo():
    var = np.array([4.0])
    circular = expected_norm(var, var, np.zeros(1))[0]
    assert circular == pytest.approx(2.0 * np.sqrt(np.pi / 2.0), rel=1e-9)  # Rayleigh mean
    line = expected_norm(var, np.zeros(1), np.zeros(1))[0]
    assert line == pytest.approx(2.0 * np.sqrt(2.0 / np.pi), rel=1e-3)  # half-normal mean (kinked integrand)
    cov = np.array([[9.0, 2.0], [2.0, 1.0]])
    draws = np.random.default_rng(0).multivariate_normal([0, 0], cov, 200_000)
    assert expected_norm(cov[0, :1], cov[1, 1:], cov[0, 1:])[0] == pytest.approx(np.linalg.norm(draws, axis=1).mean(), rel=0.01)


def test_summaries_are_rms_over_the_frames_of_each_bin():
    bound = _bound(NoiseConfig())
    rows = summarise_bound(bound, DISTANCES_NM)
    assert [r.n for r in rows] == [2, 1, 1, 1, 1]  # 1 and 2 NM share the (0, 2] bin
    assert rows[0].along_rms_m == pytest.approx(np.sqrt(np.mean(bound.covariance_m2[:2, 0, 0])))
    assert rows[4].horizontal_rms_m == pytest.approx(bound.horizontal_sigma_m[5])
    assert rows[4].expected_euclidean_m < rows[4].horizontal_rms_m  # E|e| <= sqrt(E|e|^2)
