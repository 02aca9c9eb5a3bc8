"""Metrics on hand-built cases: geodesic offsets resolved in the runway frame, degree errors, MAPE, bins, summaries."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from pyproj import Geod

from towerkit.evaluate.accuracy import mape_pct, position_errors, predicted_geodetic, score
from towerkit.evaluate.result import EvaluationReport, paper_checks, read_report
from towerkit.evaluate.stats import Summary, distance_bin_index
from towerkit.geo import RunwayFrame, geodesic_inverse

from .evaluate_helpers import eval_set, registry

GEOD = Geod(ellps="WGS84")


@pytest.fixture(scope="module")
def frame() -> RunwayFrame:
    return RunwayFrame.of(registry().airport("WSSS"), "02L")


def test_distance_bins_are_open_on_the_left_and_closed_on_the_right():
    dtt = np.array([0.0, 1e-9, 2.0, 2.0 + 1e-9, 5.5, 8.0, 10.0, 10.0 + 1e-9, -1.0])
    assert distance_bin_index(dtt).tolist() == [-1, 0, 0, 1, 2, 3, 4, -1, -1]


def test_summary_matches_hand_arithmetic():
    s = Summary.of(np.array([1.0, 2.0, 3.0, 4.0, np.nan]))
    assert s.n == 4 and s.mean == 2.5 and s.median == 2.5
    assert s.std == pytest.approx(math.sqrt(((1.5**2) * 2 + (0.5**2) * 2) / 3))  # sample std, ddof = 1
    assert s.p95 == pytest.approx(3.0 + 0.85 * 1.0)  # linear interpolation at rank 0.95 * 3 = 2.85
    assert s.rms == pytest.approx(math.sqrt(np.mean([1.0, 4.0, 9.0, 16.0])))
    assert Summary.of(np.array([7.0])).std is None and Summary.of(np.array([])).mean is None


def _errors(frame: RunwayFrame, lat, lon, h, pred_lat, pred_lon):
    """Errors of a prediction given in latitude/longitude: its runway metres are what such a method would report."""
    along, cross, _ = frame.geodetic_to_runway(np.asarray(pred_lat, float), np.asarray(pred_lon, float), np.asarray(h, float))
    return position_errors(frame, lat, lon, h, np.column_stack([along, cross]), pred_lat, pred_lon)


def _on_centreline(frame: RunwayFrame, dtt_nm: float, cross_m: float = 0.0) -> tuple[float, float, float]:
    along = float(frame.along_for_touchdown_distance_m(dtt_nm))
    lat, lon, h = frame.runway_to_geodetic(along, cross_m, 300.0)
    return float(lat), float(lon), float(h)


@pytest.mark.parametrize("dtt_nm", [1.0, 5.0, 9.5])
def test_100_m_along_the_runway_course_is_100_m_along_track_and_no_cross_track(frame, dtt_nm):
    lat, lon, h = _on_centreline(frame, dtt_nm)
    # The geodesic through the threshold, continued from the aircraft towards it: the landing direction there.
    azimuth, _, _ = GEOD.inv(lon, lat, frame.threshold_lon_deg, frame.threshold_lat_deg)
    lon2, lat2, _ = GEOD.fwd(lon, lat, azimuth, 100.0)
    e = _errors(frame, [lat], [lon], [h], [lat2], [lon2])
    assert e.along_m[0] == pytest.approx(100.0, abs=1e-3)
    assert e.cross_m[0] == pytest.approx(0.0, abs=1e-3)
    assert e.euclidean_m[0] == pytest.approx(100.0, abs=1e-6)
    assert e.dtt_nm[0] == pytest.approx(dtt_nm, abs=1e-9)


def test_offset_to_the_right_of_the_course_is_positive_cross_track(frame):
    lat, lon, h = _on_centreline(frame, 6.0, cross_m=40.0)
    lon2, lat2, _ = GEOD.fwd(lon, lat, frame.runway.course_deg + 90.0, 25.0)
    e = _errors(frame, [lat], [lon], [h], [lat2], [lon2])
    assert e.cross_m[0] == pytest.approx(25.0, abs=0.01)  # meridian convergence over 11 km: millimetres
    assert abs(e.along_m[0]) < 0.02
    lon3, lat3, _ = GEOD.fwd(lon, lat, frame.runway.course_deg - 90.0, 25.0)
    assert _errors(frame, [lat], [lon], [h], [lat3], [lon3]).cross_m[0] == pytest.approx(-25.0, abs=0.01)


def test_degree_errors_and_mape_by_hand(frame):
    truth_lat, truth_lon = np.array([1.0, 2.0]), np.array([100.0, 104.0])
    pred_lat, pred_lon = np.array([1.01, 1.98]), np.array([101.0, 103.0])
    e = _errors(frame, truth_lat, truth_lon, np.zeros(2), pred_lat, pred_lon)
    assert e.lat_1e5deg == pytest.approx([1000.0, -2000.0])
    assert e.lon_1e5deg == pytest.approx([1e5, -1e5])
    assert mape_pct(pred_lat, truth_lat) == pytest.approx((0.01 / 1.0 + 0.02 / 2.0) / 2 * 100)  # 1.0 %
    assert mape_pct(pred_lon, truth_lon) == pytest.approx((1 / 100 + 1 / 104) / 2 * 100)
    lat_summary = Summary.of(e.lat_1e5deg)
    assert lat_summary.mean == pytest.approx(-500.0) and lat_summary.std == pytest.approx(math.sqrt(2) * 1500.0)


def test_missing_predictions_are_not_scored(frame):
    e = _errors(frame, [1.3, 1.31], [103.9, 103.91], [0.0, 0.0], [np.nan, 1.31], [np.nan, 103.91])
    assert e.predicted.tolist() == [False, True]
    assert np.isnan(e.along_m[0]) and e.euclidean_m[1] == pytest.approx(0.0, abs=1e-6)


def test_score_groups_by_distance_time_of_day_and_camera_count(frame):
    samples = eval_set().with_any_detection()
    pred = samples.runway_m.copy()
    pred[:, 0] += 30.0  # 30 m further along everywhere
    pred[::7] = np.nan  # every 7th frame unpredicted
    result = score("shifted", frame, samples, pred[:, :2])
    m = result.metrics
    predicted = np.isfinite(pred[:, 0])
    assert m.n_frames == len(samples) and m.n_predicted == int(predicted.sum())
    assert sum(g.n for g in m.by_distance) == m.n_predicted
    assert sum(g.n for g in m.by_time_of_day) == m.n_predicted
    assert [g.label for g in m.by_time_of_day] == ["06:00", "12:00"]
    assert sum(g.n for g in m.by_camera_count) == m.n_predicted
    for g in m.by_distance:
        assert g.along_m.mean == pytest.approx(30.0, abs=0.01) and g.along_abs_m.mean == pytest.approx(30.0, abs=0.01)
        assert g.cross_abs_m.mean == pytest.approx(0.0, abs=0.01)
        assert g.euclidean_m.mean == pytest.approx(30.0, abs=0.02)
    assert m.bin(10.0) is m.by_distance[4] and m.bin(3.0) is None


def test_score_rejects_misaligned_predictions(frame):
    samples = eval_set(seeds=(1,))
    with pytest.raises(ValueError, match="do not match"):
        score("bad", frame, samples, np.zeros((3, 2)))


@pytest.mark.parametrize("with_height", [False, True])
def test_score_in_runway_metres_equals_the_geodetic_round_trip_it_replaced(frame, monkeypatch, with_height):
    """`score` reads a method's runway metres directly and converts to WGS84 once; the path it replaced (runway ->
    WGS84 -> runway for along/cross, predicted ellipsoidal height for up) gives the same errors to 1e-8 m."""
    samples = eval_set(seeds=(1,)).with_any_detection()
    rng = np.random.default_rng(3)
    pred = samples.runway_m + rng.normal(size=(len(samples), 3)) * [60.0, 6.0, 9.0]
    pred = pred if with_height else pred[:, :2]
    pred[::9] = np.nan
    calls = []
    convert = RunwayFrame.runway_to_geodetic
    monkeypatch.setattr(RunwayFrame, "runway_to_geodetic", lambda self, *a: calls.append(1) or convert(self, *a))
    result = score("m", frame, samples, pred)
    assert len(calls) == 1  # the report's one conversion

    ok = np.isfinite(pred).all(axis=1)
    up = pred[:, 2] if with_height else samples.runway_m[:, 2]
    lat, lon, h = (np.asarray(v) for v in convert(frame, np.where(ok, pred[:, 0], 0.0), np.where(ok, pred[:, 1], 0.0),
                                                   np.where(ok, up, 0.0)))
    along, cross, _ = frame.geodetic_to_runway(lat, lon, samples.h_ell_m)
    t_along, t_cross, _ = frame.geodetic_to_runway(samples.lat_deg, samples.lon_deg, samples.h_ell_m)
    _, distance = geodesic_inverse(samples.lat_deg, samples.lon_deg, lat, lon)
    e = result.errors
    assert np.array_equal(e.predicted, ok)
    np.testing.assert_allclose(e.along_m[ok], (along - t_along)[ok], rtol=0, atol=1e-8)
    np.testing.assert_allclose(e.cross_m[ok], (cross - t_cross)[ok], rtol=0, atol=1e-8)
    np.testing.assert_array_equal(e.euclidean_m[ok], distance[ok])
    np.testing.assert_array_equal(e.lat_1e5deg[ok], ((lat - samples.lat_deg) * 1e5)[ok])
    if with_height:
        np.testing.assert_allclose(e.up_m[ok], (h - samples.h_ell_m)[ok], rtol=0, atol=1e-9)
    else:
        assert e.up_m is None and result.pred_h_ell_m is None
    overall = result.metrics.overall
    assert overall.n == int(ok.sum())
    assert overall.along_abs_m.mean == pytest.approx(np.abs(along - t_along)[ok].mean(), abs=1e-8)
    assert overall.cross_m.p95 == pytest.approx(np.percentile((cross - t_cross)[ok], 95.0), abs=1e-8)
    assert overall.euclidean_m.median == np.median(distance[ok])
    assert result.metrics.mape_lat_pct == mape_pct(lat[ok], samples.lat_deg[ok])
    lat2, lon2, _ = predicted_geodetic(frame, pred, samples.runway_m[:, 2])
    np.testing.assert_array_equal(lat2, result.pred_lat_deg)
    np.testing.assert_array_equal(result.pred_runway_m, pred)


def test_report_json_has_no_nan_and_round_trips(tmp_path, frame):
    samples = eval_set(seeds=(1,)).with_any_detection()
    pred = np.full((len(samples), 2), np.nan)  # nothing predicted: every statistic undefined
    metrics = score("nothing", frame, samples, pred).metrics
    report = EvaluationReport(dataset={"n": len(samples)}, noise={}, nominal=(metrics,), reference_method="nothing",
                              paper_checks=paper_checks(metrics, ()))
    text = report.to_json()
    assert "NaN" not in text and json.loads(text)["nominal"][0]["overall"]["euclidean_m"]["mean"] is None
    path = tmp_path / "metrics.json"
    path.write_text(text)
    assert read_report(path) == report
    assert [c.bin_nm for c in report.paper_checks] == [2.0, 4.0, 6.0, 8.0, 10.0]
    assert report.paper_checks[0].paper_euclidean_mean_m == 16.7 and report.paper_checks[0].ours_euclidean_mean_m is None


def _bound_row(label: str, rms: float, profile_rms: float, path_rms: float):
    from towerkit.evaluate.bound import BoundBin

    return BoundBin(label=label, n=10, along_rms_m=rms, cross_rms_m=1.0, up_rms_m=1.0, horizontal_rms_m=rms,
                    horizontal_median_m=rms, expected_euclidean_m=0.8 * rms, along_rms_profile_m=profile_rms,
                    horizontal_rms_profile_m=profile_rms, expected_euclidean_profile_m=0.8 * profile_rms,
                    horizontal_rms_path_m=path_rms, expected_euclidean_path_m=0.8 * path_rms)


def test_paper_checks_say_which_prior_a_figure_needs(frame):
    from towerkit.evaluate.report import comparison_table

    samples = eval_set(seeds=(1,)).with_any_detection()
    pred = samples.runway_m[:, :2] + [10.0, 0.0]
    ours = score("ours", frame, samples, pred).metrics
    # paper RMS: 32.8, 8.2, 22.4, 84.1, 54.5 m; bounds (no prior, on profile, on path):
    bound = (_bound_row("(0,2]", 25.0, 20.0, 10.0), _bound_row("(2,4]", 20.0, 5.0, 2.0),
             _bound_row("(4,6]", 30.0, 25.0, 10.0), _bound_row("(6,8]", 100.0, 90.0, 85.0),
             _bound_row("(8,10]", 50.0, 40.0, 30.0))
    checks = paper_checks(ours, bound)
    assert [c.paper_below_bound for c in checks] == [False, True, True, True, False]
    assert [c.paper_below_profile_bound for c in checks] == [False, False, True, True, False]
    assert [c.paper_below_path_bound for c in checks] == [False, False, False, True, False]
    assert checks[0].ours_at_or_below_paper  # 10 m everywhere beats 16.7 m at 2 NM, not 6.6 m at 4 NM
    assert checks[1].ours_euclidean_mean_m == pytest.approx(10.0, abs=0.01) and not checks[1].ours_at_or_below_paper
    report = EvaluationReport(dataset={}, noise={}, nominal=(ours,), reference_method="ours", paper_checks=checks)
    rows = comparison_table(report).splitlines()[2:]
    assert rows[0].endswith("possible without priors |") and rows[4].endswith("possible without priors |")
    assert "needs a trajectory prior" in rows[1] and "needs the lateral path" in rows[2]
    assert "**impossible** (even on the known path)" in rows[3]


def test_acceptance_checks_compare_means_bin_by_bin(frame):
    from towerkit.evaluate.result import ConditionResult, acceptance_checks

    samples = eval_set(seeds=(1,)).with_any_detection()

    def shifted(name: str, metres: float):
        return score(name, frame, samples, samples.runway_m[:, :2] + [metres, 0.0]).metrics

    ours, good, bad = shifted("learned", 5.0), shifted("geometric multi-view", 50.0), shifted("monocular", 4.0)
    miscal = ConditionResult(condition="miscalibration 0.5 deg common", kind="miscalibration", methods=(ours, good))
    checks = acceptance_checks(ours, (good,), (miscal,), paper_checks(ours, ()))
    assert [c.passed for c in checks] == [True, True, True]  # 5 m: below every paper mean (smallest 6.6 m)
    checks = acceptance_checks(ours, (good, bad), (miscal,), paper_checks(ours, ()))
    assert checks[0].passed is False and "best baseline 4.0" in checks[0].detail
    ten = shifted("learned", 10.0)
    assert acceptance_checks(ten, (good,), (), paper_checks(ten, ()))[1].passed is False  # 10 m > 6.6 m at 4 NM
    assert acceptance_checks(ten, (good,), (), paper_checks(ten, ()))[2].passed is None  # no miscalibration run
    assert acceptance_checks(None, (good,), (), ()) == ()
