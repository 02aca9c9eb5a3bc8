"""The oracle test double: true boxes through the real towerkit.detect.noise.DetectorNoise, seeded per frame."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from towerkit.detect.registry import DetectorRegistry
from towerkit.errors import DataError, DetectorError
from towerkit.detect.noise import DetectorNoise, NoiseConfig

FRAME = np.zeros((1080, 1920, 3), np.uint8)


@pytest.fixture(scope="module")
def registry():
    return DetectorRegistry()


def truth_fn(i: int) -> np.ndarray:
    return np.array([[500.0 + i, 400.0, 30.0, 10.0], [1500.0, 300.0 - i, 8.0, 3.0]])


def test_exact_mode_returns_the_visible_true_boxes_inside_the_image(registry):
    truth = [(np.array([[10.0, 20.0, 30.0, 10.0], [2000.0, 20.0, 30.0, 10.0], [50.0, 60.0, 5.0, 2.0]]),
              np.array([True, True, False]))]
    oracle = registry.create("oracle", truth=truth, noise="none")
    dets = oracle(FRAME)
    np.testing.assert_array_equal(dets.xywh, [[10.0, 20.0, 30.0, 10.0]])  # off-image and invisible rows dropped
    assert dets.class_id.tolist() == [4] and oracle.info.name == "oracle" and not oracle.info.wants_tiling
    assert len(oracle(FRAME)) == 0  # frame 1 has no truth


def test_noise_is_the_detector_noise_model_drawn_per_frame(registry):
    noise = DetectorNoise(NoiseConfig(miss_prob_large=0.0, miss_prob_small=0.0))
    oracle = registry.create("oracle", truth=truth_fn, noise=noise, seed=11)
    got = [oracle(FRAME) for _ in range(3)]
    for i, dets in enumerate(got):
        detected, noisy = noise.observe(truth_fn(i), np.ones(2, bool), (1920, 1080), np.random.default_rng([11, i]))
        np.testing.assert_array_equal(dets.xywh, noisy[detected])
        assert 0 < np.abs(dets.xywh - truth_fn(i)).max() < 5  # jittered, not exact
    # frame i's boxes do not depend on the frames asked for before it
    again = registry.create("oracle", truth=truth_fn, noise=noise, seed=11)
    np.testing.assert_array_equal(again.detect_index(2, (1920, 1080)).xywh, got[2].xywh)
    other_seed = registry.create("oracle", truth=truth_fn, noise=noise, seed=12)
    assert not np.array_equal(other_seed(FRAME).xywh, got[0].xywh)


def test_default_noise_misses_about_the_stated_rate(registry):
    oracle = registry.create("oracle", truth=lambda i: np.array([[960.0, 540.0, 4.0, 2.0]]))  # 4 px: 15 % misses
    found = sum(len(oracle(FRAME)) for _ in range(400))
    assert 0.80 * 400 < found < 0.90 * 400


def test_false_positives_come_with_a_lower_score(registry):
    noise = DetectorNoise(NoiseConfig(false_positives_per_frame=3.0))
    oracle = registry.create("oracle", truth=truth_fn, noise=noise, false_positive_score=0.2)
    scores = np.concatenate([oracle(FRAME).score for _ in range(20)])
    assert (scores == np.float32(0.2)).sum() > 20 and (scores == 1.0).sum() > 30


def test_truth_csv_for_the_command_line(registry, tmp_path):
    table = pd.DataFrame({
        "frame": [0, 0, 1, 1], "camera_id": ["cam-a", "cam-b", "cam-a", "cam-b"], "dtt_nm": [9.0, 9.0, 8.9, 8.9],
        "visible": [1, 1, 0, 1], "true_x_px": [100.0, 200.0, None, 210.0], "true_y_px": [50.0, 60.0, None, 61.0],
        "true_w_px": [9.0, 8.0, None, 8.0], "true_h_px": [3.0, 3.0, None, 3.0],
    })
    path = tmp_path / "truth.csv"
    table.to_csv(path, index=False)
    oracle = registry.create("oracle", truth_csv=str(path), camera_id="cam-b", noise="none")
    np.testing.assert_array_equal(oracle(FRAME).xywh, [[200.0, 60.0, 8.0, 3.0]])
    np.testing.assert_array_equal(oracle(FRAME).xywh, [[210.0, 61.0, 8.0, 3.0]])
    first_a = registry.create("oracle", truth_csv=str(path), camera_id="cam-a", noise="none")
    first_a(FRAME)
    assert len(first_a(FRAME)) == 0  # frame 1 of cam-a is not visible
    with pytest.raises(DetectorError, match="several cameras; set camera_id"):
        registry.create("oracle", truth_csv=str(path))
    with pytest.raises(DataError, match="no rows for camera 'cam-z'.*cam-a, cam-b"):
        registry.create("oracle", truth_csv=str(path), camera_id="cam-z")


def test_oracle_needs_truth_and_valid_noise(registry):
    with pytest.raises(DetectorError, match="needs truth"):
        registry.create("oracle")
    with pytest.raises(DetectorError, match="noise must be"):
        registry.create("oracle", truth=[], noise="loud")
    with pytest.raises(DetectorError, match=r"boxes \(N, 4\)"):
        registry.create("oracle", truth=lambda i: np.zeros((2, 3)))(FRAME)


def test_oracle_spec_is_a_stage_through_the_noise_model_it_names():
    from towerkit.detect.backends.oracle import oracle_spec
    from towerkit.detect.noise import NoiseConfig
    from towerkit.detect.registry import create_detector
    from towerkit.detect.stage import DetectionStage

    exact = NoiseConfig(centre_sigma_px=0.0, size_sigma_px=0.0, size_sigma_frac=0.0, miss_prob_large=0.0,
                        miss_prob_small=0.0)
    image = np.zeros((100, 200, 3), np.uint8)
    truth = [np.array([[100.0, 50.0, 30.0, 8.0]])] * 3

    def chosen(spec):
        stage = DetectionStage(create_detector("oracle", truth=truth, **spec.settings_for("c")), spec)
        assert stage.mode == "direct" and stage.temporal is None  # truth, not pixels: no tiles, no running mean
        return [stage(image).chosen_xywh for _ in truth]

    assert all(np.array_equal(box, truth[0][0]) for box in chosen(oracle_spec(7, exact)))
    noisy = chosen(oracle_spec(7))  # the default model: jittered, the same on every run of one seed
    assert not np.array_equal(noisy[0], truth[0][0]) and np.array_equal(noisy[1], chosen(oracle_spec(7))[1])
    assert not np.array_equal(noisy[1], chosen(oracle_spec(8))[1])
    assert oracle_spec(1, truth_csv={"c": "t.csv"}).settings_for("c") == {"seed": 1, "truth_csv": "t.csv", "camera_id": "c"}
