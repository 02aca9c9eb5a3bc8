"""The "learned + track filter" method on simulated approaches: per-scenario restarts, causal scoring, suite wiring."""

from __future__ import annotations

import numpy as np
import pytest

from towerkit.evaluate.accuracy import score
from towerkit.evaluate.suite import SuiteOptions, run_suite
from towerkit.evaluate.box_ekf import BOX_EKF
from towerkit.evaluate.report import render_markdown
from towerkit.evaluate.tracking import TRACKED, smoothed_name, tracked_result
from towerkit.positioning import Positioner
from towerkit.track import MeasurementNoise, TrackerConfig, track_positions

from .evaluate_helpers import CAMERAS, eval_set, wsss_geometry

NOISE = MeasurementNoise(bins_nm=(10.0,), along_sigma_m=(40.0,), cross_sigma_m=(4.0,), source="test")
SIGMA = np.array([40.0, 4.0])


def noisy_predictions(samples, seed: int = 0) -> np.ndarray:
    """Truth plus white noise of the table's far-bin sigma (along, cross)."""
    rng = np.random.default_rng(seed)
    return samples.runway_m[:, :2] + rng.normal(size=(len(samples), 2)) * SIGMA


class NoisyTruth(Positioner):
    """A "model" whose per-frame answer (runway metres) is given: the truth plus white noise, one row per frame-set."""

    camera_ids = CAMERAS
    min_box_width_px = (0.0, 0.0)
    with_height = False

    def __init__(self, runway_m: np.ndarray) -> None:
        self.runway_m = runway_m

    def _estimate_m(self, boxes_px: np.ndarray, used: np.ndarray) -> np.ndarray:
        return self.runway_m


def test_track_filter_beats_white_noise_predictions_and_restarts_per_approach():
    geometry = wsss_geometry()
    samples = eval_set(seeds=(1, 2), noise=None).with_any_detection()
    learned = score("learned", geometry.frame, samples, noisy_predictions(samples))
    config = TrackerConfig(measurement=NOISE, process_psd=(1.0, 0.1, 0.1))  # white noise only: smoother than the default
    result, status = tracked_result(geometry.frame, samples, learned, config)
    assert result.method == TRACKED and result.metrics.n_predicted == len(samples)
    assert (status == "init").sum() == 2  # one track per scenario, no re-initialisation
    assert result.metrics.overall.euclidean_m.mean < 0.7 * learned.metrics.overall.euclidean_m.mean
    first = np.flatnonzero(status == "init")
    np.testing.assert_allclose(result.pred_lat_deg[first], learned.pred_lat_deg[first], atol=1e-9)


@pytest.mark.parametrize("with_height", [False, True])
def test_tracked_method_filters_runway_metres_as_the_geodetic_round_trip_did(with_height, monkeypatch):
    """The filter reads the learned method's runway metres directly and its output is converted to WGS84 once; the
    path it replaced (learned lat/lon/height -> runway frame -> filter) gives the same metrics to 1e-6 m."""
    geometry = wsss_geometry()
    frame = geometry.frame
    samples = eval_set(seeds=(1, 2), noise=None).with_any_detection()
    pred = noisy_predictions(samples)
    if with_height:
        pred = np.column_stack([pred, samples.runway_m[:, 2] + np.random.default_rng(1).normal(size=len(samples)) * 5.0])
    pred[5:9] = np.nan
    noise = NOISE.model_copy(update={"up_sigma_m": (5.0,)}) if with_height else NOISE
    config = TrackerConfig(measurement=noise, process_psd=(1.0, 0.1, 0.1))
    learned = score("learned", frame, samples, pred)
    calls = []
    convert = type(frame).runway_to_geodetic
    monkeypatch.setattr(type(frame), "runway_to_geodetic", lambda self, *a: calls.append(1) or convert(self, *a))
    result, status = tracked_result(frame, samples, learned, config)
    assert len(calls) == 1
    monkeypatch.undo()

    height = learned.pred_h_ell_m if with_height else samples.h_ell_m
    along, cross, up = frame.geodetic_to_runway(learned.pred_lat_deg, learned.pred_lon_deg, height)
    z = np.stack([along, cross, up] if with_height else [along, cross], axis=1)
    z[~np.isfinite(learned.pred_lat_deg)] = np.nan
    old = np.full(z.shape, np.nan)
    for scenario in dict.fromkeys(samples.scenario_id.tolist()):
        rows = np.flatnonzero(samples.scenario_id == scenario)
        rows = rows[np.argsort(samples.t_s[rows], kind="stable")]
        old[rows] = track_positions(samples.t_s[rows], z[rows], config, frame.touchdown_along_m).position_m
    replaced = score("old", frame, samples, old)
    np.testing.assert_allclose(result.pred_runway_m, old, rtol=0, atol=1e-6)
    for name in ("along_abs_m", "cross_abs_m", "euclidean_m", "lat_1e5deg"):
        new_summary, old_summary = getattr(result.metrics.overall, name), getattr(replaced.metrics.overall, name)
        assert new_summary.mean == pytest.approx(old_summary.mean, abs=1e-6), name
        assert new_summary.p95 == pytest.approx(old_summary.p95, abs=1e-6), name
    assert result.metrics.n_predicted == replaced.metrics.n_predicted


def test_suite_reports_the_tracked_method_beside_the_reference():
    geometry = wsss_geometry()
    samples = eval_set(seeds=(1,), noise=None)

    predictor = NoisyTruth(noisy_predictions(samples.with_any_detection()))

    options = SuiteOptions(baselines=False, bound=True, camera_missing=False, miscalibration_deg=(), noise_factor=None,
                           tracker=TrackerConfig(measurement=NOISE, process_psd=(1.0, 0.1, 0.1)))
    output = run_suite(geometry, samples, {"learned": predictor}, options)
    report = output.report
    smoothed = smoothed_name(3.0)
    assert [m.method for m in report.nominal] == ["learned", TRACKED, smoothed, BOX_EKF]
    assert output.extra["box_ekf_status"].shape == (len(output.samples),)
    errors = {m.method: m.overall.euclidean_m.mean for m in report.nominal}
    assert errors[smoothed] < errors[TRACKED] < errors["learned"]  # white noise: both sides of a frame help
    # the bound over time: below the per-frame bound in every bin, and looser for the filter's larger q
    assert set(report.posterior_bound) == {"trajectories", "track filter"}
    for over_time, per_frame in zip(report.posterior_bound["trajectories"], report.bound):
        if per_frame.expected_euclidean_m is not None:
            assert over_time.expected_euclidean_m < per_frame.expected_euclidean_m
    assert "## Bound over time" in render_markdown(report)
    assert report.tracked_method == TRACKED and len(report.tracked_paper_checks) == 5
    assert [c.name for c in report.checks][1:3] == [
        "learned at or below the paper's Table II (Euclidean mean) in every bin",
        "learned + track filter at or below the paper's Table II in every bin"]
    assert output.extra["track_status"].shape == (len(output.samples),)
    untracked = run_suite(geometry, samples, {"learned": predictor}, options.model_copy(update={"track": False}))
    assert [m.method for m in untracked.report.nominal] == ["learned"] and untracked.report.tracked_method is None
    assert untracked.report.posterior_bound == {}


def test_tracked_method_needs_frame_times():
    geometry = wsss_geometry()
    samples = eval_set(seeds=(1,), noise=None).with_any_detection()
    from dataclasses import replace

    timeless = replace(samples, t_s=None)
    learned = score("learned", geometry.frame, timeless, noisy_predictions(timeless))
    with pytest.raises(ValueError, match="t_s"):
        tracked_result(geometry.frame, timeless, learned, TrackerConfig(measurement=NOISE))
