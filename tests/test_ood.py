"""The out-of-distribution stage on a tiny real run: the test scenarios re-flown with other approach settings (fields
main's ApproachConfig has, pinned to one value), the section in metrics.json and report.md, the checks, the cache
and the leakage guard."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from towerkit.errors import DataError
from towerkit.evaluate.bootstrap import MeanInterval, MethodIntervals
from towerkit.evaluate.ood import OodCondition, ood_bins
from towerkit.evaluate.result import read_report
from towerkit.evaluate.stats import bin_labels
from towerkit.evaluate.suite import GEOMETRIC, GEOMETRIC_PRIOR, SuiteOptions
from towerkit.evaluate.tracking import TRACKED
from towerkit.sim.flight.scenarios import ScenarioSpec
from towerkit.workflows.evaluate_runs import REFERENCE, evaluate_runs, refuse_seen_scenarios, write_output
from towerkit.workflows.ood import OodConfig, run_ood, simulate_condition, source_config, with_ood

from .evaluate_helpers import registry
from .test_evaluate_report import PNG_MAGIC, dataset, run_dir, towerkit  # noqa: F401  (module fixtures: 10 scenarios, a tiny run)

SUITE = SuiteOptions(bound=False, camera_missing=False, miscalibration_deg=(), noise_factor=None)
SAME = OodCondition(name="unchanged", overrides={"start_altitude_offset_m": (-60.0, 60.0)}, note="the nominal range")
HIGH = OodCondition(name="start 150 m high", overrides={"start_altitude_offset_m": (150.0, 150.0)}, note="pinned")
WIDE = OodCondition(name="start 900 m right", overrides={"start_cross_m": (900.0, 900.0)}, note="pinned")
UNKNOWN = OodCondition(name="no such field", overrides={"no_such_field_m": 1.0})
BAD = OodCondition(name="bad range", overrides={"start_cross_m": (10.0, -10.0)})


@pytest.fixture(scope="module")
def scored(dataset, run_dir, tmp_path_factory):  # noqa: F811
    out = tmp_path_factory.mktemp("ood") / "report"
    models = {REFERENCE: run_dir, "same run again": run_dir}
    nominal = evaluate_runs(models, dataset, None, SUITE, registry())
    config = OodConfig(conditions=(SAME, HIGH, WIDE, UNKNOWN, BAD), track=True, all_runs=True)
    ood = run_ood(models, dataset, out, nominal, config, SUITE, registry())
    output = with_ood(nominal, ood)
    write_output(out, output, models)
    return out, nominal, ood


def _means(row: MethodIntervals) -> list[float | None]:
    return [g.mean for g in row.by_distance]


def test_section_table_and_figure_are_written(scored):
    out, _, ood = scored
    report = read_report(out / "metrics.json")
    assert report.ood.model_dump(mode="json") == ood.model_dump(mode="json")  # (tuples come back as lists)
    assert [c.condition for c in report.ood.conditions] == ["unchanged", "start 150 m high", "start 900 m right",
                                                             "no such field", "bad range"]
    assert [m.method for m in report.ood.condition("start 150 m high").methods] == [
        REFERENCE, "same run again", TRACKED, GEOMETRIC, GEOMETRIC_PRIOR]
    text = (out / "report.md").read_text()
    section = text[text.index("## Out of distribution"):]
    assert "| start 150 m high |" in section and "| nominal |" in section and "<= 1.5x nominal" in section
    assert "ApproachConfig has no field no_such_field_m" in section
    assert (out / "ood.png").read_bytes().startswith(PNG_MAGIC) and "(ood.png)" in text
    names = [c.name for c in report.checks]
    assert any("1.5x its nominal error under every OOD condition" in n for n in names)
    assert (out / "ood" / "start-150-m-high" / "manifest.json").is_file()


def test_unchanged_approach_reproduces_the_nominal_boxes_and_errors(scored, dataset):  # noqa: F811
    _, nominal, ood = scored
    same = ood.condition("unchanged")
    for method in (REFERENCE, GEOMETRIC, GEOMETRIC_PRIOR, TRACKED):
        assert _means(same.method(method)) == _means(ood.nominal_method(method))
        assert same.method(method).overall.mean == ood.nominal_method(method).overall.mean
    assert [b.ratio_to_nominal for b in same.bins if b.ratio_to_nominal is not None] == [1.0] * 5
    assert same.within_1_5x_nominal is True
    source = pd.read_csv(dataset / "boxes.csv", dtype={"scenario_id": str})
    tests = pd.read_csv(dataset / "scenarios.csv", dtype={"scenario_id": str}).query("split == 'test'")["scenario_id"]
    flown = pd.read_csv(Path(same.data_dir) / "boxes.csv", dtype={"scenario_id": str})
    pd.testing.assert_frame_equal(flown, source[source["scenario_id"].isin(tests)].reset_index(drop=True))
    reported = nominal.report.method(REFERENCE)
    assert _means(ood.nominal_method(REFERENCE)) == pytest.approx([g.euclidean_m.mean for g in reported.by_distance],
                                                                  rel=1e-12)  # the same frames, another summation


def test_an_offset_changes_the_errors(scored):
    _, _, ood = scored
    for name in ("start 150 m high", "start 900 m right"):
        condition = ood.condition(name)
        assert condition.status == "scored"
        for method in (REFERENCE, GEOMETRIC):
            assert _means(condition.method(method)) != _means(ood.nominal_method(method))
    high = pd.read_csv(Path(ood.condition("start 150 m high").data_dir) / "scenarios.csv")
    assert (high["start_up_m"] > 400.0).all()  # flown 150 m above the 1,000-ft-ish level segment


def test_unknown_field_and_invalid_value_are_skipped_with_the_reason(scored):
    _, _, ood = scored
    unknown, bad = ood.condition("no such field"), ood.condition("bad range")
    assert unknown.status == bad.status == "skipped" and not unknown.methods and unknown.data_dir is None
    assert "no field no_such_field_m" in unknown.reason
    assert "start_cross_m" in bad.reason and "low <= high" in bad.reason


def test_checks_follow_from_the_reported_numbers(scored):
    _, _, ood = scored
    nominal = ood.nominal_method(REFERENCE)
    for condition in (c for c in ood.conditions if c.status == "scored"):
        learned, geometric = condition.method(REFERENCE), condition.method(GEOMETRIC)
        for b, ours, base, geo in zip(condition.bins, learned.by_distance, nominal.by_distance, geometric.by_distance):
            assert (b.learned_m, b.nominal_m, b.geometric_m) == (ours.mean, base.mean, geo.mean)
            if ours.mean is not None and base.mean is not None:
                assert b.within_1_5x_nominal == (ours.mean <= 1.5 * base.mean)
                assert b.ratio_to_nominal == pytest.approx(ours.mean / base.mean)
            if ours.mean is not None and geo.mean is not None:
                assert b.at_or_below_geometric == (ours.mean <= geo.mean)
        measured = [b.at_or_below_geometric for b in condition.bins if b.at_or_below_geometric is not None]
        assert condition.at_or_below_geometric == all(measured)
    scored_ = [c for c in ood.conditions if c.status == "scored"]
    assert ood.within_1_5x_nominal == all(c.within_1_5x_nominal for c in scored_)


def _row(name: str, means: list[float | None]) -> MethodIntervals:
    labels = bin_labels((0.0, 2.0, 4.0, 6.0))
    groups = tuple(MeanInterval(label=label, n_frames=1, n_approaches=1, mean=m, low=None, high=None)
                   for label, m in zip(labels, means))
    return MethodIntervals(method=name, by_distance=groups, overall=groups[0].model_copy(update={"label": "all"}))


def test_bin_checks_from_hand_made_numbers():
    learned = _row("learned", [15.0, 16.0, None])
    nominal = _row("learned", [10.0, 10.0, 10.0])
    geometric = _row("geo", [15.0, 12.0, 5.0])
    labels = [learned.by_distance[i].label for i in range(3)]
    bins = ood_bins(learned, nominal, geometric, edges_nm=(0.0, 2.0, 4.0, 6.0))
    assert [b.bin_label for b in bins] == labels
    assert [b.within_1_5x_nominal for b in bins] == [True, False, None]  # 15 <= 15 passes, 16 > 15 fails
    assert [b.at_or_below_geometric for b in bins] == [True, False, None]
    assert [b.ratio_to_nominal for b in bins] == [1.5, 1.6, None]


def test_cache_and_leakage_guard(dataset, run_dir, tmp_path):  # noqa: F811
    from towerkit.data import load_dataset
    from towerkit.train import read_config
    from towerkit.workflows.evaluate_runs import geometry_of

    data = load_dataset(dataset)
    geometry, base = geometry_of(data, registry()), source_config(data)
    test = data.scenarios[data.scenarios["split"] == "test"].iloc[:1]
    specs = [ScenarioSpec(str(r.scenario_id), 0, str(r.time_of_day), "test", int(r.seed)) for r in test.itertuples()]
    out, reused = simulate_condition(geometry, base, specs, tmp_path / "one", reuse=True)
    assert not reused and simulate_condition(geometry, base, specs, out, reuse=True) == (out, True)
    other = base.model_copy(update={"approach": base.approach.model_copy(update={"start_cross_m": (5.0, 5.0)})})
    assert simulate_condition(geometry, other, specs, out, reuse=True) == (out, False)  # another config: re-flown
    refuse_seen_scenarios({REFERENCE: run_dir}, load_dataset(out).scenarios, out)  # a test scenario: accepted
    seen = read_config(run_dir).dataset["split"]["train"][0]
    row = data.scenarios[data.scenarios["scenario_id"] == seen].iloc[0]
    leaked = [ScenarioSpec(seen, 0, str(row["time_of_day"]), "test", int(row["seed"]))]  # a train scenario as test
    flown, _ = simulate_condition(geometry, other, leaked, tmp_path / "leak", reuse=False)
    with pytest.raises(DataError, match=f"test scenario {seen} has the seed of training scenario"):
        refuse_seen_scenarios({REFERENCE: run_dir}, load_dataset(flown).scenarios, flown)


def test_benchmark_runs_the_stage_after_the_evaluation(dataset, run_dir, tmp_path):  # noqa: F811
    from towerkit.workflows.benchmark import BenchmarkConfig, run_paper_benchmark
    from towerkit.sim.observation.dataset import DatasetConfig
    from towerkit.sim.flight.trajectory import ApproachConfig

    config = BenchmarkConfig.quick_config(
        data_dir=dataset, model_dir=run_dir, one_view_cameras=(), suite=SUITE.model_copy(update={"track": False}),
        dataset=DatasetConfig(n_scenarios=10, seed=0, approach=ApproachConfig(fps=0.5)),
        ood=OodConfig(conditions=(HIGH, UNKNOWN)))
    stages: list[str] = []
    out = tmp_path / "bench"
    outcome = run_paper_benchmark(out, config, registry(), stage=lambda name, *_: stages.append(name))
    assert stages == ["simulate", "train learned", "evaluate", "out of distribution", "box scale",
                      "video: render, detect, score", "done"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert [c["status"] for c in metrics["ood"]["conditions"]] == ["scored", "skipped"]
    assert metrics["ood"]["conditions"][0]["data_dir"] == str(out / "ood" / "start-150-m-high")
    assert "out of distribution" in outcome.seconds and "## Out of distribution" in (out / "report.md").read_text()
    quick = BenchmarkConfig.quick_config()
    assert quick.ood is not None and len(quick.ood.conditions) == 4 and len(BenchmarkConfig().ood.conditions) == 16


def test_evaluate_cli_runs_the_stage_with_the_default_conditions(dataset, run_dir, tmp_path, monkeypatch, capsys):  # noqa: F811
    from towerkit.evaluate.ood import DEFAULT_CONDITIONS, condition_approach
    from towerkit.sim.flight.trajectory import ApproachConfig

    out = tmp_path / "r"
    code, _, stderr = towerkit(monkeypatch, capsys, "evaluate", "--model", str(run_dir), "--data", str(dataset),
                               "--out", str(out), "--no-robustness", "--no-bound", "--no-track", "--ood")
    assert code == 0, stderr
    ood = read_report(out / "metrics.json").ood
    assert [c.condition for c in ood.conditions] == [c.name for c in DEFAULT_CONDITIONS]
    for condition, wanted in zip(ood.conditions, DEFAULT_CONDITIONS):  # skipped exactly where this towerkit lacks a field
        flyable = not isinstance(condition_approach(ApproachConfig(), wanted), str)
        assert condition.status == ("scored" if flyable else "skipped")
        assert flyable or "has no field" in condition.reason


def test_bound_under_each_condition_is_reported_beside_the_checks(dataset, run_dir, tmp_path):  # noqa: F811
    """The unchanged approach has exactly the nominal bound (ratio 1); a path 900 m off the centreline another one."""
    suite = SUITE.model_copy(update={"bound": True})
    models = {REFERENCE: run_dir}
    nominal = evaluate_runs(models, dataset, None, suite, registry())
    ood = run_ood(models, dataset, tmp_path / "o", nominal, OodConfig(conditions=(SAME, WIDE)), suite, registry())
    same, wide = ood.condition("unchanged"), ood.condition("start 900 m right")
    nominal_bound = {b.label: b.expected_euclidean_m for b in nominal.report.bound}
    for b in same.bins:
        assert b.bound_m == pytest.approx(nominal_bound[b.bin_label], rel=1e-9) and b.bound_ratio_to_nominal == pytest.approx(1.0)
    assert any(abs(b.bound_ratio_to_nominal - 1.0) > 0.01 for b in wide.bins if b.bound_ratio_to_nominal is not None)
    output = with_ood(nominal, ood)
    write_output(tmp_path / "r", output, models)
    assert "; bound x1.00)" in (tmp_path / "r" / "report.md").read_text()
