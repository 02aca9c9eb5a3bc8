"""The "learned + track filter" method on simulated approaches: per-scenario restarts, causal scoring, suite wiring."""

from __future__ import annotations

import numpy as np
import pytest

from towerkit.evaluate.metrics import score_runway
from towerkit.evaluate.suite import SuiteOptions, run_suite
from towerkit.evaluate.tracking import TRACKED, tracked_result
from towerkit.track import MeasurementNoise, TrackerConfig

from .evaluate_helpers import eval_set, wsss_geometry

NOISE = MeasurementNoise(bins_nm=(10.0,), along_sigma_m=(40.0,), cross_sigma_m=(4.0,), source="test")
SIGMA = np.array([40.0, 4.0])


def noisy_predictions(samples, seed: int = 0) -> np.ndarray:
    """Truth plus white noise of the table's far-bin sigma (along, cross)."""
    rng = np.random.default_rng(seed)
    return samples.runway_m[:, :2] + rng.normal(size=(len(samples), 2)) * SIGMA


def test_track_filter_beats_white_noise_predictions_and_restarts_per_approach():
    geometry = wsss_geometry()
    samples = eval_set(seeds=(1, 2), noise=None).with_any_detection()
    learned = score_runway("learned", geometry.frame, samples, noisy_predictions(samples))
    config = TrackerConfig(measurement=NOISE, process_psd=(1.0, 0.1, 0.1))  # white noise only: smoother than the default
    result, status = tracked_result(geometry.frame, samples, learned, config)
    assert result.method == TRACKED and result.metrics.n_predicted == len(samples)
    assert (status == "init").sum() == 2  # one track per scenario, no re-initialisation
    assert result.metrics.overall.euclidean_m.mean < 0.7 * learned.metrics.overall.euclidean_m.mean
    first = np.flatnonzero(status == "init")
    np.testing.assert_allclose(result.pred_lat_deg[first], learned.pred_lat_deg[first], atol=1e-9)


def test_suite_reports_the_tracked_method_beside_the_reference():
    geometry = wsss_geometry()
    samples = eval_set(seeds=(1,), noise=None)

    def predictor(boxes_px, detected):  # a "model" whose per-frame answer is the truth plus white noise
        rows = np.flatnonzero(np.asarray(detected).any(axis=1))
        pred = np.full((len(detected), 2), np.nan)
        pred[rows] = noisy_predictions(samples.with_any_detection())
        lat, lon, _ = geometry.frame.runway_to_geodetic(pred[:, 0], pred[:, 1], 0.0)
        return lat, lon, None

    options = SuiteOptions(baselines=False, bound=False, camera_missing=False, miscalibration_deg=(), noise_factor=None,
                           tracker=TrackerConfig(measurement=NOISE, process_psd=(1.0, 0.1, 0.1)))
    output = run_suite(geometry, samples, {"learned": predictor}, options)
    report = output.report
    assert [m.method for m in report.nominal] == ["learned", TRACKED]
    assert report.tracked_method == TRACKED and len(report.tracked_paper_checks) == 5
    assert [c.name for c in report.checks][1:3] == [
        "learned at or below the paper's Table II (Euclidean mean) in every bin",
        "learned + track filter at or below the paper's Table II in every bin"]
    assert output.extra["track_status"].shape == (len(output.samples),)
    untracked = run_suite(geometry, samples, {"learned": predictor}, options.model_copy(update={"track": False}))
    assert [m.method for m in untracked.report.nominal] == ["learned"] and untracked.report.tracked_method is None


def test_tracked_method_needs_frame_times():
    geometry = wsss_geometry()
    samples = eval_set(seeds=(1,), noise=None).with_any_detection()
    from dataclasses import replace

    timeless = replace(samples, t_s=None)
    learned = score_runway("learned", geometry.frame, timeless, noisy_predictions(timeless))
    with pytest.raises(ValueError, match="t_s"):
        tracked_result(geometry.frame, timeless, learned, TrackerConfig(measurement=NOISE))
