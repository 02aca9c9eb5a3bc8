"""The box EKF (towerkit.track.box_ekf): the coordinated-turn step, far below its seeds' error on a simulated
approach, recovery from a wild first seed, causality."""

from __future__ import annotations

import math

import numpy as np
import pytest

from towerkit.evaluate.accuracy import score
from towerkit.evaluate.box_ekf import BOX_EKF, box_ekf_positions, box_ekf_result
from towerkit.evaluate.stats import distance_bin_index
from towerkit.track import MeasurementNoise
from towerkit.track.box_ekf import BoxEkf, BoxEkfConfig, coordinated_turn

from .evaluate_helpers import eval_set, wsss_geometry

SEED_NOISE = MeasurementNoise(bins_nm=(10.0,), along_sigma_m=(40.0,), cross_sigma_m=(4.0,), source="test")


def test_coordinated_turn_step():
    x = np.array([-1000.0, 0.0, 300.0, 70.0, 0.0, 0.0, -3.5])
    straight = coordinated_turn(x, 2.0)
    np.testing.assert_allclose(straight[:3], [-860.0, 0.0, 293.0])
    turning = x.copy()
    turning[5] = math.radians(3.0)  # a standard-rate turn to the right
    later = coordinated_turn(turning, 1.0)
    assert later[1] > 0.0 and later[4] == pytest.approx(math.radians(3.0))
    assert math.hypot(later[0] - x[0], later[1]) == pytest.approx(70.0, rel=1e-3)  # chord of a 3 deg arc
    full_circle = coordinated_turn(turning, 120.0)
    np.testing.assert_allclose(full_circle[:2], x[:2], atol=1e-6)
    nearly_straight = turning.copy()
    nearly_straight[5] = 1e-9
    np.testing.assert_allclose(coordinated_turn(nearly_straight, 2.0)[:2], straight[:2], atol=1e-5)


def _seeds(samples, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return samples.runway_m[:, :2] + rng.normal(size=(len(samples), 2)) * np.array([40.0, 4.0])


def test_the_boxes_locate_far_better_than_the_seeds_and_the_filter_is_causal():
    geometry = wsss_geometry()
    samples = eval_set(seeds=(1,)).with_any_detection()
    seeds = _seeds(samples)
    learned = score("seeds", geometry.frame, samples, seeds)
    result, status = box_ekf_result(geometry, samples, learned, SEED_NOISE)
    assert result.method == BOX_EKF
    bins = distance_bin_index(samples.dtt_nm)
    ekf_error = np.hypot(*(result.pred_runway_m[:, :2] - samples.runway_m[:, :2]).T)
    seed_error = np.hypot(*(seeds - samples.runway_m[:, :2]).T)
    for b in range(4):  # 2..8 NM: the seeds are 40 m along; at 2 fps the boxes alone do better, most near in
        inside = bins == b
        assert np.nanmean(ekf_error[inside]) < np.nanmean(seed_error[inside]) / (4.0 if b == 0 else 1.5), b
    assert (status == "tracking").mean() > 0.9
    up_error = np.abs(result.pred_runway_m[:, 2] - samples.runway_m[:, 2])
    assert np.nanmedian(up_error) < 5.0  # the height comes from the boxes, not the profile it started at
    head = len(samples) // 3
    first, _ = box_ekf_positions(geometry, samples.take(np.arange(head)),
                                 score("seeds", geometry.frame, samples.take(np.arange(head)), seeds[:head]), SEED_NOISE)
    np.testing.assert_array_equal(first, result.pred_runway_m[:head])


def test_a_wild_first_seed_is_recovered_from():
    geometry = wsss_geometry()
    samples = eval_set(seeds=(1,)).with_any_detection()
    seeds = _seeds(samples)
    seeds[0, 0] += 3000.0  # the first learned estimate 3 km off: the track starts there
    positions, status = box_ekf_positions(geometry, samples, score("seeds", geometry.frame, samples, seeds),
                                          SEED_NOISE)
    error = np.hypot(*(positions[:, :2] - samples.runway_m[:, :2]).T)
    assert error[0] > 2000.0
    settled = samples.t_s > samples.t_s[0] + 30.0
    assert np.nanmedian(error[settled]) < 20.0
    assert {"reseed", "rejected"} & set(status.tolist()) or error[5] < 100.0


def test_the_iterated_update_lands_a_far_seed_on_the_boxes_with_an_honest_sigma():
    """A track started 4 km off its aircraft at 10 NM (a fleet model's seed can be; its sigma says 1 km): one
    linear update stops about 670 m short claiming a 114 m sigma and the next frames are gated out; relinearising
    while the step is large lands within its sigma and keeps the following frames."""
    geometry = wsss_geometry()
    samples = eval_set(seeds=(1,)).with_any_detection()
    start = int(np.flatnonzero(samples.detected.all(axis=1) & (samples.dtt_nm > 9.0))[0])
    sigma = np.array([1000.0, 100.0])
    up = float(geometry.profile_up_m(np.array([samples.runway_m[start, 0] + 4000.0]))[0])
    landed = {}
    for iterations in (1, BoxEkfConfig().max_iterations):
        ekf = BoxEkf(geometry.projector(), geometry.frame.runway.course_deg, geometry.assumed_pitch_deg, geometry.noise,
                     BoxEkfConfig(max_iterations=iterations))
        steps = [ekf.step(float(samples.t_s[k]), samples.boxes_px[k], samples.detected[k],
                          samples.runway_m[k, :2] + np.array([4000.0, 0.0]), sigma, up) for k in range(start, start + 3)]
        error = steps[1].position_m[0] - samples.runway_m[start + 1, 0]
        landed[iterations] = (abs(error), abs(error) / steps[1].sigma_m[0], [s.status for s in steps[1:]])
    plain, iterated = landed[1], landed[BoxEkfConfig().max_iterations]
    assert plain[1] > 4.0 and plain[2][1] == "rejected"  # short of the aircraft and sure of it: the next box is gated out
    assert iterated[0] < 250.0 and iterated[1] < 2.0 and iterated[2] == ["tracking", "tracking"]


def test_a_track_started_on_one_camera_trusts_that_seed_as_the_one_view_table_says():
    """A two-camera rig's first frame of an approach that one camera alone saw: its estimate reads range from the
    box width only (7 km off here, as the master's s04 fleet seed was). With the all-frames sigma (650 m, the
    master's) the triangulated frames after it are gated out until the coasting limit drops the track; with the
    one-view table's sigma (2 km, about 3x, as the validation tables show) the first of them is accepted and the
    iterated update lands the track on the boxes."""
    from dataclasses import replace

    geometry = wsss_geometry()
    samples = eval_set(seeds=(1,)).with_any_detection()
    start = int(np.flatnonzero(samples.detected.all(axis=1) & (samples.dtt_nm > 9.0))[0])
    samples = samples.take(np.arange(start, len(samples)))
    detected, boxes = samples.detected.copy(), samples.boxes_px.copy()
    detected[0, 1], boxes[0, 1] = False, np.nan
    samples = replace(samples, detected=detected, boxes_px=boxes)
    seeds = _seeds(samples)
    seeds[0, 0] += 7000.0
    learned = score("seeds", geometry.frame, samples, seeds)
    all_frames = MeasurementNoise(bins_nm=(10.0,), along_sigma_m=(650.0,), cross_sigma_m=(50.0,), source="test")
    one_view = all_frames.model_copy(update={"one_view_along_sigma_m": (2000.0,), "one_view_cross_sigma_m": (150.0,)})
    first_10_s = samples.t_s < samples.t_s[0] + 10.0
    outcome = {}
    for name, table in (("all frames", all_frames), ("one view", one_view)):
        positions, status = box_ekf_positions(geometry, samples, learned, table)
        error = np.hypot(*(positions[:, :2] - samples.runway_m[:, :2]).T)
        outcome[name] = (status, float(np.mean(error[first_10_s][1:])))
    status, error = outcome["all frames"]
    assert status[0] == "init" and (status[1:5] == "rejected").all() and error > 1000.0
    status, error = outcome["one view"]
    assert status[0] == "init" and (status[1:] == "tracking").mean() > 0.95 and error < 150.0
