"""Robustness perturbations: miscalibrated descriptors, cameras out of service, re-drawn detector noise."""

from __future__ import annotations

import numpy as np
import pytest

from towerkit.errors import DataError
from towerkit.evaluate.robustness import miscalibrated, miscalibration_offsets, redraw_detections
from towerkit.evaluate.suite import geometric_result
from towerkit.evaluate.baselines import LeastSquaresConfig
from towerkit.detect.noise import NoiseConfig

from .evaluate_helpers import CAMERAS, eval_set, registry, wsss_geometry


def test_miscalibrated_descriptor_turns_only_the_optical_axis():
    camera = registry().camera("wsss-cam1")
    wrong = miscalibrated(camera, 153.0, -0.5)
    assert wrong.orientation.azimuth_deg == pytest.approx((camera.orientation.azimuth_deg + 153.0) % 360.0)
    assert wrong.orientation.elevation_deg == pytest.approx(camera.orientation.elevation_deg - 0.5)
    assert wrong.position == camera.position and wrong.intrinsics == camera.intrinsics
    assert camera.orientation.azimuth_deg == 207.3  # the original is untouched
    assert miscalibration_offsets(CAMERAS, 0.2, "common") == {"wsss-cam1": (0.2, 0.2), "wsss-cam2": (0.2, 0.2)}
    assert miscalibration_offsets(CAMERAS, 0.2, "opposed") == {"wsss-cam1": (0.2, 0.2), "wsss-cam2": (-0.2, -0.2)}
    with pytest.raises(ValueError, match="pattern"):
        miscalibration_offsets(CAMERAS, 0.2, "random")


def test_miscalibration_biases_the_geometric_baseline():
    samples = eval_set(seeds=(1,), noise=None).with_any_detection()
    g = wsss_geometry()
    config = LeastSquaresConfig()
    exact = geometric_result("exact", g, samples, config).metrics
    wrong = [miscalibrated(c, 0.5, 0.0) for c in g.cameras]
    shifted = geometric_result("wrong", g, samples, config, cameras=wrong).metrics
    # a common 0.5 deg azimuth error moves the bearing by range * 0.5 deg sideways
    far = shifted.bin(10.0)
    assert far.cross_abs_m.mean == pytest.approx(10.0 * 1852 * np.radians(0.5), rel=0.25)
    assert far.euclidean_m.mean > 20 * exact.bin(10.0).euclidean_m.mean


def test_camera_out_of_service():
    samples = eval_set(seeds=(1,))
    without = samples.without_cameras(["wsss-cam2"])
    assert not without.detected[:, 1].any() and np.isnan(without.boxes_px[:, 1]).all()
    assert np.array_equal(without.detected[:, 0], samples.detected[:, 0])
    assert np.array_equal(without.true_boxes_px, samples.true_boxes_px, equal_nan=True)
    with pytest.raises(DataError, match="wsss-cam9"):
        samples.without_cameras(["wsss-cam9"])


def test_redrawn_noise_is_reproducible_independent_and_scaled():
    samples = eval_set(seeds=(1, 2))
    sizes = {c: (1920, 1080) for c in CAMERAS}
    seeds = {"s01": 11, "s02": 12}
    doubled = NoiseConfig().scaled(2.0)
    a = redraw_detections(samples, doubled, sizes, seeds, extra_seed=1)
    b = redraw_detections(samples, doubled, sizes, seeds, extra_seed=1)
    c = redraw_detections(samples, doubled, sizes, seeds, extra_seed=2)
    assert np.array_equal(a.boxes_px, b.boxes_px, equal_nan=True)
    assert not np.array_equal(a.boxes_px, c.boxes_px, equal_nan=True)
    assert not (a.detected & ~a.visible).any()
    jitter = (a.boxes_px - a.true_boxes_px)[a.detected][:, 0]
    assert jitter.std() == pytest.approx(2 * NoiseConfig().centre_sigma_px, rel=0.1)
    base = (samples.boxes_px - samples.true_boxes_px)[samples.detected][:, 0]
    assert base.std() == pytest.approx(NoiseConfig().centre_sigma_px, rel=0.1)
    with pytest.raises(KeyError, match="s02"):
        redraw_detections(samples, doubled, sizes, {"s01": 11})
