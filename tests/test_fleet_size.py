"""The aircraft's size as an unknown (issue 17 item 4): the Cramer-Rao bound with a nuisance size (Schur complement,
the fleet prior, over time) and the box EKF's size state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from towerkit.camera.box_projection import BoxProjector
from towerkit.evaluate.accuracy import score
from towerkit.evaluate.bound import cramer_rao_bound
from towerkit.evaluate.fleet import FleetReport, fleet_bins, fleet_report, fleet_tracked_check, fleet_type_result
from towerkit.evaluate.posterior_bound import posterior_covariance
from towerkit.evaluate.size_bound import (expected_error_bins, fleet_size_prior, posterior_covariance_with_size,
                                          schur_position_information, size_bound)
from towerkit.evaluate.bootstrap import method_intervals
from towerkit.evaluate.stats import distance_bin_index
from towerkit.sim.flight.fleet import fleet_size_spread
from towerkit.track.box_ekf import BoxEkf, BoxEkfConfig

from .evaluate_helpers import eval_set, true_attitude, wsss_geometry


def _spd(rng: np.random.Generator, n: int = 4) -> np.ndarray:
    a = rng.normal(size=(n, n))
    return a @ a.T + 0.1 * np.eye(n)


def test_schur_complement_is_the_inverse_of_the_position_block_of_the_inverse():
    rng = np.random.default_rng(3)
    f = np.stack([_spd(rng) for _ in range(5)])
    for prior in (0.0, 1.0 / 0.3**2):
        eff = schur_position_information(f, prior)
        full = f + np.diag([0.0, 0.0, 0.0, prior])
        for k in range(len(f)):
            np.testing.assert_allclose(eff[k], np.linalg.inv(np.linalg.inv(full[k])[:3, :3]), rtol=1e-9, atol=1e-12)
            # a nuisance never adds information: F_pp - F_eff is positive semi-definite
            assert np.linalg.eigvalsh(f[k, :3, :3] - eff[k]).min() > -1e-9
    uncoupled = np.zeros((1, 4, 4))
    uncoupled[0, :3, :3] = np.eye(3)
    np.testing.assert_array_equal(schur_position_information(uncoupled)[0], np.eye(3))  # no size information: F_pp


def test_fleet_size_prior_is_fit_s_spread_around_the_weighted_mean_log_span():
    counts = {"B738": 3, "A359": 1}
    mean, sigma = fleet_size_prior(counts)
    assert sigma == fleet_size_spread(counts)
    from towerkit.sim.flight.aircraft import aircraft_type
    expected = (3 * math.log(aircraft_type("B738").span_m) + math.log(aircraft_type("A359").span_m)) / 4
    assert mean == pytest.approx(expected)


@pytest.fixture(scope="module")
def one_approach():
    geometry = wsss_geometry()
    samples = eval_set(seeds=(1,)).with_any_detection()
    return geometry, samples


def test_the_bound_with_the_size_unknown_is_never_below_the_bound_with_it_known(one_approach):
    geometry, samples = one_approach
    attitude = true_attitude(samples)
    slope = geometry.profile_slope(samples.runway_m[:, 0])
    size = size_bound(geometry.projector(), samples.runway_m, attitude, samples.true_boxes_px, samples.detected,
                      geometry.noise, 0.3, slope)
    reference = cramer_rao_bound(geometry.projector(), samples.runway_m, attitude, samples.true_boxes_px,
                                 samples.detected, geometry.noise, slope)
    np.testing.assert_allclose(size.known.covariance_m2, reference.covariance_m2, rtol=1e-9)
    two = samples.n_cameras >= 2
    known = size.known.horizontal_var_m2
    prior = size.fleet_prior.horizontal_var_m2
    none = size.no_prior.horizontal_var_m2
    assert np.all(prior[two] >= known[two] * (1 - 1e-9)) and np.all(none[two] >= prior[two] * (1 - 1e-9))
    # one camera, size unknown, no prior: range and size are one unknown -> unbounded; with the prior it is finite
    one = samples.n_cameras == 1
    assert one.any() and np.all(size.unbounded_no_prior[one]) and not size.unbounded_no_prior[two].any()
    assert np.all(np.isfinite(prior[one])) and np.all(prior[one] > 4.0 * known[one])
    bins = expected_error_bins(size.no_prior, samples.dtt_nm, samples.n_cameras)
    assert any(b["mean_m"] == float("inf") and b["unbounded_share"] > 0 for b in bins.values())
    # over time: a constant size is learned from the two views, so the fleet prior costs little; known = the
    # project's posterior bound
    psd, v0 = (0.05, 0.02, 0.06), (15.0, 5.0, 3.0)
    over_known = posterior_covariance_with_size(samples.t_s, samples.scenario_id, size.information4, psd, v0, None)
    np.testing.assert_allclose(over_known, posterior_covariance(samples.t_s, samples.scenario_id,
                                                                size.known.information_m2inv, psd, v0), rtol=1e-9)
    over_prior = posterior_covariance_with_size(samples.t_s, samples.scenario_id, size.information4, psd, v0, 0.3)
    h_known = over_known[:, 0, 0] + over_known[:, 1, 1]
    h_prior = over_prior[:, 0, 0] + over_prior[:, 1, 1]
    assert np.all(h_prior >= h_known * (1 - 1e-6))
    late = samples.t_s > samples.t_s[0] + 60.0
    assert np.median(h_prior[late] / h_known[late]) < 1.2


def _run(projector: BoxProjector, geometry, samples, seeds: np.ndarray, config: BoxEkfConfig):
    ekf = BoxEkf(projector, geometry.frame.runway.course_deg, geometry.assumed_pitch_deg, geometry.noise, config)
    positions, scales = np.full((len(samples), 3), np.nan), np.full(len(samples), np.nan)
    for i in range(len(samples)):
        up = float(geometry.profile_up_m(np.array([seeds[i, 0]]))[0])
        estimate = ekf.step(float(samples.t_s[i]), samples.boxes_px[i], samples.detected[i], seeds[i],
                            np.array([40.0, 4.0]), up)
        positions[i] = estimate.position_m
        scales[i] = estimate.size_scale if estimate.size_scale is not None else np.nan
    return positions, scales


def test_the_size_state_learns_an_a320_seen_through_a_hull_30_percent_too_small():
    from dataclasses import replace

    from towerkit.sim.flight.aircraft import aircraft_type

    geometry = replace(wsss_geometry(), aircraft=aircraft_type("A320"))
    samples = eval_set(seeds=(1,), aircraft_code="A320").with_any_detection()
    rng = np.random.default_rng(0)
    seeds = samples.runway_m[:, :2] + rng.normal(size=(len(samples), 2)) * np.array([40.0, 4.0])
    base = geometry.projector()
    small = BoxProjector(base.frame, base.cameras, base.points_body * 0.7)
    fixed, _ = _run(small, geometry, samples, seeds, BoxEkfConfig())
    sized, scales = _run(small, geometry, samples, seeds, BoxEkfConfig(size_state=True, size_prior_sigma=0.3))
    assert scales[-1] * 0.7 == pytest.approx(1.0, abs=0.03)  # the true size within 3 %
    late = samples.t_s > samples.t_s[0] + 60.0
    assert np.nanmedian(np.abs(scales[late] * 0.7 - 1.0)) < 0.03
    error = {name: np.hypot(*(p[:, :2] - samples.runway_m[:, :2]).T) for name, p in (("fixed", fixed), ("sized", sized))}
    bins = distance_bin_index(samples.dtt_nm)
    for b in range(3):  # 0-6 NM: the learned size beats the wrong fixed one
        inside = bins == b
        assert np.nanmean(error["sized"][inside]) < 0.5 * np.nanmean(error["fixed"][inside]), b
    # with the size state off the filter is the 7-state one (its estimates carry no size)
    assert BoxEkf(small, 0.0, 0.0, geometry.noise).step(0.0, samples.boxes_px[0], samples.detected[0], seeds[0],
                                                        np.array([40.0, 4.0]), 300.0).size_scale is None


def test_tracked_fleet_bins_and_their_check_follow_from_the_numbers():
    scenario = np.repeat(["s1", "s2"], 50)
    dtt = np.tile(np.linspace(0.5, 9.5, 50), 2)
    single = method_intervals("single", np.full(100, 10.0), scenario, dtt)
    per_frame = method_intervals("fleet", np.full(100, 15.0), scenario, dtt)
    typed = method_intervals("with type", np.full(100, 12.0), scenario, dtt)
    t_with = method_intervals("ekf typed", np.full(100, 2.0), scenario, dtt)
    t_without = method_intervals("ekf sized", np.where(dtt > 8.0, 5.0, 3.0), scenario, dtt)
    bounds = {"(0,2]": {"known_m": 1.0, "no_prior_m": None, "fleet_prior_m": 30.0, "no_prior_unbounded_share": 0.1}}
    result = fleet_type_result("A320", "narrow-body", 35.8, (1.0, 1.0), "x",
                               [per_frame, typed, t_with, t_without], "fleet", "with type", single, 0.0,
                               tracked=("ekf sized", "ekf typed"), bounds=bounds)
    first = result.bins[0]
    assert first.tracked_ratio == pytest.approx(1.5) and first.tracked_within_limit
    assert first.bound_fleet_prior_ratio_to_single_type == pytest.approx(3.0) and first.bound_no_prior_m is None
    assert result.bins[-1].tracked_ratio == pytest.approx(2.5) and result.bins[-1].tracked_within_limit is False
    assert result.tracked_within_limit is False and result.within_limit is True
    names = {"with_type": "with type", "without_type": "no type", "fleet": "fleet", "geometric": "geo",
             "single_type": "single", "tracked_with_type": "ekf typed", "tracked_without_type": "ekf sized"}
    report = fleet_report({"A320": 1.0}, "B738", "d", "r", names, [single], [result], 0.0, (45.0, 0.32))
    check = fleet_tracked_check(report)
    assert check is not None and check.passed is False and "A320 (10 NM x2.50)" in check.detail
    assert FleetReport.model_validate_json(report.model_dump_json()) == report
    assert fleet_tracked_check(report.model_copy(update={"tracked_without_type_method": None})) is None
    assert fleet_bins(per_frame, typed, single)[0].tracked_ratio is None


def _through_the_b738_hull(code: str):
    """An approach flown by `code` seen through the B738 hull (the geometry a tower not told the type has), its
    noisy seeds, and the default mix's counts and joint span-height prior."""
    from dataclasses import replace

    from towerkit.evaluate.size_bound import fleet_span_height_prior
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.sim.flight.fleet import DEFAULT_FLEET

    hull = aircraft_type("B738")
    geometry = replace(wsss_geometry(), aircraft=hull)
    samples = eval_set(seeds=(1,), aircraft_code=code).with_any_detection()
    rng = np.random.default_rng(0)
    seeds = samples.runway_m[:, :2] + rng.normal(size=(len(samples), 2)) * np.array([40.0, 4.0])
    counts = {c: 1 for c in DEFAULT_FLEET.codes}
    return hull, geometry, samples, seeds, counts, fleet_span_height_prior(counts)


def test_a_wide_body_seen_through_a_narrow_body_hull_needs_the_height_state():
    """An A333 through the B738 hull: one uniform scale cannot give it the flatter proportions (h/w 0.28 against
    0.36); the span-height state with the fleet's joint prior learns both and locates it near the typed filter."""
    from towerkit.evaluate.box_ekf import with_size_state, with_span_height_state
    from towerkit.sim.flight.aircraft import aircraft_type

    wide = aircraft_type("A333")
    hull, geometry, samples, seeds, _, joint = _through_the_b738_hull("A333")
    assert joint[4] > 0.9  # across the mix, height grows with span
    uniform = with_size_state(BoxEkfConfig(), hull.span_m, joint[0], joint[1])
    both = with_span_height_state(BoxEkfConfig(), hull.span_m, hull.height_m, joint)
    projector = geometry.projector()
    ekf = BoxEkf(projector, geometry.frame.runway.course_deg, geometry.assumed_pitch_deg, geometry.noise, both)
    positions = np.full((len(samples), 3), np.nan)
    last = None
    for i in range(len(samples)):
        up = float(geometry.profile_up_m(np.array([seeds[i, 0]]))[0])
        last = ekf.step(float(samples.t_s[i]), samples.boxes_px[i], samples.detected[i], seeds[i], np.array([40.0, 4.0]), up)
        positions[i] = last.position_m
    assert last.size_scale == pytest.approx(wide.span_m / hull.span_m, rel=0.08)
    assert last.height_scale == pytest.approx(wide.height_m / hull.height_m, rel=0.08)
    flat, _ = _run(projector, geometry, samples, seeds, uniform)
    bins = distance_bin_index(samples.dtt_nm)
    near = bins == 0
    error = np.hypot(*(positions[:, :2] - samples.runway_m[:, :2]).T)
    error_uniform = np.hypot(*(flat[:, :2] - samples.runway_m[:, :2]).T)
    assert np.nanmean(error[near]) < 0.5 * np.nanmean(error_uniform[near])


def test_the_fleet_stage_s_tracked_rows_and_bound_fields_on_one_approach():
    from dataclasses import replace

    from towerkit.evaluate.size_bound import fleet_span_height_prior
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.track import MeasurementNoise, TrackerConfig
    from towerkit.track.box_ekf import BoxEkfConfig
    from towerkit.workflows.fleet import method_names, size_state_words, tracked_rows, type_bounds

    geometry = replace(wsss_geometry(), aircraft=aircraft_type("E190"))
    samples = eval_set(seeds=(1,), aircraft_code="E190").with_any_detection()
    rng = np.random.default_rng(1)
    seeds = np.hstack([samples.runway_m[:, :2] + rng.normal(size=(len(samples), 2)) * np.array([40.0, 4.0]),
                       samples.runway_m[:, 2:]])
    estimate = score("seeds", geometry.frame, samples, seeds)
    noise = MeasurementNoise(bins_nm=(10.0,), along_sigma_m=(40.0,), cross_sigma_m=(4.0,), source="test")
    names = method_names("learned")
    prior = fleet_span_height_prior({"B738": 1, "E190": 1, "A359": 1})
    rows = tracked_rows(names, geometry, aircraft_type("B738"), samples, estimate, estimate, (noise, noise),
                        BoxEkfConfig(), prior)
    assert set(rows) == {names["tracked_with_type"], names["tracked_without_type"]}
    assert "span and length" in rows[names["tracked_without_type"]].metrics.description
    near = distance_bin_index(samples.dtt_nm) <= 1
    for result in rows.values():  # both far below the 40 m seeds inside 4 NM
        error = np.hypot(*(result.pred_runway_m[near, :2] - samples.runway_m[near, :2]).T)
        assert np.nanmean(error) < 10.0
    bounds = type_bounds(geometry, samples, 0.3, TrackerConfig())
    first = bounds["(0,2]"]
    assert first["fleet_prior_m"] >= first["known_m"] and first["posterior_fleet_prior_m"] >= 0.99 * first["posterior_known_m"]
    assert "span-height" in size_state_words(prior)


def _bank_run(bank, samples, seeds: np.ndarray):
    positions, best = np.full((len(samples), 3), np.nan), np.full(len(samples), -1)
    estimates = []
    for i in range(len(samples)):
        estimate = bank.step(float(samples.t_s[i]), samples.boxes_px[i], samples.detected[i], seeds[i],
                             np.array([40.0, 4.0]), 300.0)
        positions[i], best[i] = estimate.position_m, bank.best
        estimates.append(estimate)
    return positions, best, estimates


def test_a_hull_bank_of_one_member_is_that_filter_and_reports_its_box_likelihood():
    from towerkit.track.box_ekf import HullBank

    geometry = wsss_geometry()
    samples = eval_set(seeds=(1,)).with_any_detection()
    samples = samples.take(np.arange(min(len(samples), 120)))
    rng = np.random.default_rng(0)
    seeds = samples.runway_m[:, :2] + rng.normal(size=(len(samples), 2)) * np.array([40.0, 4.0])
    projector = geometry.projector()
    ekf = BoxEkf(projector, geometry.frame.runway.course_deg, geometry.assumed_pitch_deg, geometry.noise)
    alone = [ekf.step(float(samples.t_s[i]), samples.boxes_px[i], samples.detected[i], seeds[i],
                      np.array([40.0, 4.0]), 300.0) for i in range(len(samples))]
    bank = HullBank([(projector, geometry.assumed_pitch_deg, BoxEkfConfig())], geometry.frame.runway.course_deg,
                    geometry.noise)
    positions, best, banked = _bank_run(bank, samples, seeds)
    np.testing.assert_array_equal(positions, np.array([e.position_m for e in alone]))
    assert (best == 0).all() and [e.status for e in banked] == [e.status for e in alone]
    assert alone[0].status == "init" and alone[0].log_likelihood is None
    # beside a hull far too large (an A333's, size fixed) the right one wins from the start; the wrong one is pruned
    from towerkit.sim.flight.aircraft import aircraft_type

    wrong = BoxProjector.build(projector.frame, projector.cameras, aircraft_type("A333").box_points_body())
    pair = HullBank([(projector, geometry.assumed_pitch_deg, BoxEkfConfig()),
                     (wrong, geometry.assumed_pitch_deg, BoxEkfConfig())], geometry.frame.runway.course_deg,
                    geometry.noise, prune_log=30.0)
    paired, best_pair, _ = _bank_run(pair, samples, seeds)
    np.testing.assert_array_equal(paired, positions)
    assert (best_pair == 0).all() and pair.active.tolist() == [True, False] and pair.scores[0] > pair.scores[1] + 30.0
    tracked = [e.log_likelihood for e in alone if e.status == "tracking"]
    assert tracked and all(np.isfinite(tracked))
    with pytest.raises(ValueError):
        HullBank([], 0.0, geometry.noise)


def test_fleet_hull_bank_has_one_hull_per_class_the_trained_type_s_for_its_own():
    from towerkit.evaluate.box_ekf import fleet_hull_bank
    from towerkit.evaluate.size_bound import fleet_span_height_prior
    from towerkit.sim.flight.aircraft import aircraft_type

    counts = {"A320": 2, "B738": 2, "E190": 1, "A333": 1, "A359": 1, "B789": 1}
    prior = fleet_span_height_prior(counts)
    bank = fleet_hull_bank(counts, "b738", BoxEkfConfig(), prior)
    assert [h.code for h in bank.hulls] == ["B738", "E190", "A333"]  # trained class first; A333: the central wide-body
    np.testing.assert_allclose(np.exp(bank.log_priors), [4 / 8, 1 / 8, 3 / 8])
    for hull, config in zip(bank.hulls, bank.configs):
        assert config.size_state and config.size_axes == "span-height"
        assert config.size_prior_log + math.log(hull.span_m) == pytest.approx(prior[0])
        assert config.size_height_prior_log + math.log(hull.height_m) == pytest.approx(prior[2])
    assert [h.code for h in fleet_hull_bank({"A359": 3, "B789": 1}, "A320", BoxEkfConfig(), prior).hulls] == ["A359"]
    assert aircraft_type("A333").span_m > 50.0
    with pytest.raises(ValueError):
        fleet_hull_bank({"B738": 0}, "B738", BoxEkfConfig(), prior)


def test_the_hull_bank_reads_a_wide_body_through_a_wide_body_s_shape():
    """An A359 told to nobody: the B738 hull scaled to its span and height still puts its wing tips and fin where a
    narrow-body has them, and reads the range short near the runway; the bank's boxes pick the wide-body hull (the
    fleet's A333) before the last NM and its error there is the smaller (one 2 fps approach: far less evidence than
    30 fps gives)."""
    from towerkit.evaluate.box_ekf import fleet_hull_bank, hull_bank_members, with_span_height_state
    from towerkit.track.box_ekf import HullBank

    hull, geometry, samples, seeds, counts, prior = _through_the_b738_hull("A359")
    spec = fleet_hull_bank(counts, "B738", BoxEkfConfig(), prior)
    base = geometry.projector()
    bank = HullBank(hull_bank_members(spec, geometry, base), geometry.frame.runway.course_deg, geometry.noise,
                    list(spec.log_priors), spec.prune_log)
    positions, best, _ = _bank_run(bank, samples, seeds)
    narrow, _ = _run(base, geometry, samples, seeds, with_span_height_state(BoxEkfConfig(), hull.span_m, hull.height_m, prior))
    near = distance_bin_index(samples.dtt_nm) == 0
    settled = best[near][np.count_nonzero(near) // 2:]  # the last NM: the choice has settled by then
    assert spec.hulls[best[-1]].code == "A333" and np.all(settled == best[-1])
    error = {name: np.nanmean(np.hypot(*(p[near, :2] - samples.runway_m[near, :2]).T))
             for name, p in (("bank", positions), ("narrow", narrow))}
    assert error["bank"] < 0.9 * error["narrow"], error


def test_the_fleet_stage_s_no_type_row_runs_the_hull_bank():
    from dataclasses import replace

    from towerkit.evaluate.box_ekf import fleet_hull_bank
    from towerkit.evaluate.size_bound import fleet_span_height_prior
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.track import MeasurementNoise
    from towerkit.workflows.fleet import method_names, size_state_words, tracked_rows

    geometry = replace(wsss_geometry(), aircraft=aircraft_type("A333"))
    samples = eval_set(seeds=(1,), aircraft_code="A333").with_any_detection()
    samples = samples.take(np.arange(min(len(samples), 80)))
    rng = np.random.default_rng(1)
    seeds = np.hstack([samples.runway_m[:, :2] + rng.normal(size=(len(samples), 2)) * np.array([40.0, 4.0]),
                       samples.runway_m[:, 2:]])
    estimate = score("seeds", geometry.frame, samples, seeds)
    noise = MeasurementNoise(bins_nm=(10.0,), along_sigma_m=(40.0,), cross_sigma_m=(4.0,), source="test")
    counts = {"B738": 1, "A333": 1, "A359": 1}
    prior = fleet_span_height_prior(counts)
    bank = fleet_hull_bank(counts, "B738", BoxEkfConfig(), prior)
    names = method_names("learned")
    rows = tracked_rows(names, geometry, aircraft_type("B738"), samples, estimate, estimate, (noise, noise),
                        BoxEkfConfig(), prior, bank)
    row = rows[names["tracked_without_type"]]
    assert "one filter per hull of the fleet's classes (B738, A333" in row.metrics.description
    assert np.isfinite(row.pred_runway_m[5:]).all()
    assert "(B738, A333)" in size_state_words(prior, bank) and "hull" not in size_state_words(prior)
