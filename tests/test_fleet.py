"""Mixed fleets (issue 17 item 4): the fleet mix in the simulator, the type input (torch, ONNX bundle and the
runtime), and the fleet stage of the benchmark on a tiny real run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from towerkit.data import MIXED_FLEET, load_dataset
from towerkit.errors import DataError, ModelMismatchError
from towerkit.sim.flight.fleet import DEFAULT_FLEET, FleetMix, parse_fleet, size_ratios
from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset
from towerkit.sim.flight.trajectory import ApproachConfig

from .evaluate_helpers import CAMERAS, registry
from .test_evaluate_report import dataset, run_dir, towerkit  # noqa: F401  (module fixtures: 10 scenarios, a tiny run)

SLOW = ApproachConfig(fps=0.5)
TWO_TYPES = FleetMix(types={"B738": 1.0, "A359": 1.0})


def _generate(out: Path, **settings) -> Path:
    reg = registry()
    generate_dataset(reg.airport("WSSS"), "02L", [reg.camera(c) for c in CAMERAS],
                     DatasetConfig(**{"n_scenarios": 6, "approach": SLOW, **settings}), out)
    return out


@pytest.fixture(scope="module")
def mixed(tmp_path_factory) -> Path:
    return _generate(tmp_path_factory.mktemp("fleet") / "mixed", fleet=TWO_TYPES, n_scenarios=10)


def test_parse_fleet_names_the_rule():
    assert parse_fleet("default") == DEFAULT_FLEET
    assert parse_fleet("a320=2, E190=1").types == {"A320": 2.0, "E190": 1.0}
    for text, rule in (("XX=1", "unknown aircraft types"), ("A320=-1", "greater than 0"), ("A320", "TYPE=WEIGHT"),
                       ("A320=x", "TYPE=WEIGHT"), ("", "at least one")):
        with pytest.raises(ValueError, match=rule):
            parse_fleet(text)


def test_each_scenario_flies_its_drawn_type_and_the_draw_leaves_the_other_streams_alone(mixed, tmp_path):
    data = load_dataset(mixed)
    assert data.manifest["aircraft_type"] == MIXED_FLEET and data.manifest["fleet"] == TWO_TYPES.types
    seeds = data.scenarios.set_index("scenario_id")["seed"]
    drawn = {s: TWO_TYPES.draw(int(seeds[s])) for s in data.scenario_ids()}
    assert {s: data.aircraft_of(s) for s in data.scenario_ids()} == drawn
    assert set(drawn.values()) == {"B738", "A359"}, "10 scenarios of a 50/50 mix draw both types (seeded)"
    assert len(data.aircraft_types("test")) == 2
    # The same grid flown by one type: a scenario whose draw was that type has identical truth and boxes.
    single = load_dataset(_generate(tmp_path / "a359", approach=SLOW.model_copy(update={"aircraft": "A359"}),
                                    n_scenarios=10))
    same = [s for s, code in drawn.items() if code == "A359"]
    other = [s for s, code in drawn.items() if code != "A359"]
    for table in ("truth", "boxes"):
        a, b = getattr(data, table), getattr(single, table)
        pd.testing.assert_frame_equal(a[a["scenario_id"].isin(same)].reset_index(drop=True),
                                      b[b["scenario_id"].isin(same)].reset_index(drop=True))
    widths = [float(d.boxes[d.boxes["scenario_id"] == other[0]]["true_w_px"].max()) for d in (data, single)]
    assert widths[1] > 1.5 * widths[0], "the wide-body's boxes are wider than the B738's of the same scenario"


def test_a_mixed_test_split_is_refused_by_the_evaluation_with_one_line(mixed):
    from towerkit.workflows.evaluate_runs import geometry_of

    with pytest.raises(DataError, match=r"scenarios.csv: the test scenarios fly 2 aircraft types"):
        geometry_of(load_dataset(mixed), registry())


def test_a_camera_added_to_a_mixed_dataset_sees_each_scenario_s_type(mixed):
    from towerkit.sim.observation.dataset import observe_new_camera

    data = load_dataset(mixed).select_cameras(["wsss-cam1"])
    reg = registry()
    added = observe_new_camera(data, reg.camera("wsss-cam2"), reg.airport("WSSS"))
    original = load_dataset(mixed).boxes
    original = original[original["camera_id"] == "wsss-cam2"].reset_index(drop=True)
    np.testing.assert_allclose(added["true_w_px"].to_numpy(), original["true_w_px"].to_numpy(), atol=1e-4)  # 4 decimals


def test_type_input_scales_the_boxes_by_the_span_and_height_ratios(run_dir, dataset):  # noqa: F811
    from towerkit.train import TorchPositioner

    positioner = TorchPositioner.load(run_dir)
    assert positioner.trained_aircraft == "B738"
    k = positioner.size_scale("a359")
    assert k == pytest.approx(size_ratios("B738", "A359")) and k == pytest.approx((34.32 / 64.75, 12.55 / 17.05))
    assert positioner.size_scale(None) == (1.0, 1.0)
    frames = load_dataset(dataset).frames.with_any_detection()
    boxes, detected = np.nan_to_num(frames.boxes_px[:200]), frames.detected[:200]
    scaled = boxes.copy()
    scaled[..., 2] *= k[0]
    scaled[..., 3] *= k[1]
    typed = positioner.predict_batch(boxes, detected, size_scale=k).runway_m
    np.testing.assert_allclose(typed, positioner.predict_batch(scaled, detected).runway_m, atol=1e-6)
    assert np.nanmean(np.abs(typed[:, 0] - positioner.predict_batch(boxes, detected).runway_m[:, 0])) > 100.0
    with pytest.raises(DataError, match="unknown aircraft type 'XX'"):
        positioner.size_scale("XX")
    positioner.trained_aircraft = None  # as a model trained on a mixed fleet
    with pytest.raises(ModelMismatchError, match="mixed fleet"):
        positioner.size_scale("A359")


def test_bundle_and_runtime_apply_the_type_input_like_torch(run_dir, dataset, tmp_path, monkeypatch, capsys):  # noqa: F811
    from towerkit.bundle import open_bundle
    from towerkit.export import build_bundle
    from towerkit.train import TorchPositioner

    bundle = build_bundle(run_dir, tmp_path / "b.tkb").path
    onnx = open_bundle(bundle).positioner()
    assert onnx.trained_aircraft == "B738" and onnx.aircraft_sizes_m["A359"] == pytest.approx((64.75, 17.05))
    boxes = load_dataset(dataset).boxes
    rows = boxes[(boxes["detected"] == 1) & (boxes["scenario_id"] == "s05")]
    csv = tmp_path / "boxes.csv"
    rows.assign(t_s=rows["frame"] * 2.0, score=0.9)[
        ["frame", "t_s", "camera_id", "x_px", "y_px", "w_px", "h_px", "score"]].to_csv(csv, index=False)
    outputs = {}
    for label, extra in (("none", []), ("typed", ["--aircraft-type", "A359"])):
        out = tmp_path / f"{label}.csv"
        code, _, err = towerkit(monkeypatch, capsys, "run", "--bundle", str(bundle), "--detections", str(csv),
                                "--out", str(out), "--no-track", "--no-latency", *extra)
        assert code == 0, err
        outputs[label] = pd.read_csv(out)
    torch_positioner = TorchPositioner.load(run_dir)
    first = rows[rows["frame"] == rows["frame"].min()]
    by_camera = {r.camera_id: (r.x_px, r.y_px, r.w_px, r.h_px) for r in first.itertuples()}
    slot = torch_positioner.slot_boxes(by_camera)
    expected = torch_positioner.predict_batch(*slot, size_scale=torch_positioner.size_scale("A359"))[0]
    lat, lon, _ = torch_positioner.frame.runway_to_geodetic(expected.along_m, expected.cross_m, 0.0)
    typed = outputs["typed"].iloc[0]
    assert float(typed["lat_deg"]) == pytest.approx(float(lat), abs=1e-6)
    assert float(typed["lon_deg"]) == pytest.approx(float(lon), abs=1e-6)
    assert not np.allclose(outputs["typed"]["lat_deg"], outputs["none"]["lat_deg"], atol=1e-5)
    code, _, err = towerkit(monkeypatch, capsys, "run", "--bundle", str(bundle), "--detections", str(csv),
                            "--out", str(tmp_path / "bad.csv"), "--aircraft-type", "XX")
    assert code == 2 and "unknown aircraft type 'XX'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad.csv").exists()


def test_fleet_stage_scores_every_type_and_the_type_input_undoes_the_size_error(dataset, run_dir, tmp_path):  # noqa: F811
    from towerkit.evaluate.fleet import FLEET_RATIO_LIMIT
    from towerkit.evaluate.result import read_report
    from towerkit.evaluate.suite import SuiteOptions
    from towerkit.train import PhaseConfig, TrainConfig
    from towerkit.workflows.benchmark import _run_training
    from towerkit.workflows.evaluate_runs import REFERENCE, evaluate_runs, write_output
    from towerkit.workflows.fleet import FleetConfig, run_fleet, with_fleet

    suite = SuiteOptions(bound=False, camera_missing=False, miscalibration_deg=(), noise_factor=None, track=False)
    reg = registry()
    models = {REFERENCE: run_dir}
    nominal = evaluate_runs(models, dataset, None, suite, reg)
    tiny = TrainConfig(val_scenarios=1, batch_size=256, calibration=PhaseConfig(epochs=1, lr=2e-3),
                       estimator=PhaseConfig(epochs=1, lr=1e-3), finetune=PhaseConfig(epochs=0, lr=1e-4))
    trained: list[Path] = []

    def trainer(data: Path, run: Path, training: TrainConfig):
        trained.append(run)
        return _run_training(data, None, run, training, reg, None, 1)

    out = tmp_path / "bench"
    config = FleetConfig(mix=TWO_TYPES, training=tiny)
    report = run_fleet(models, REFERENCE, dataset, out, nominal, config, trainer, suite, reg)
    assert trained == [out / "runs" / "fleet"]
    assert [t.aircraft for t in report.types] == ["A359", "B738"]
    wide, same = report.type_result("A359"), report.type_result("B738")
    # B738 flown by the fleet stage is the nominal test itself: the reference's row equals its nominal row.
    nominal_mean = nominal.nominal[REFERENCE].errors.euclidean_m
    assert same.method(report.without_type_method).overall.mean == pytest.approx(float(np.nanmean(nominal_mean)), rel=1e-6)
    assert same.size_scale == (1.0, 1.0) and wide.size_scale == pytest.approx(size_ratios("B738", "A359"))
    typed = wide.method(report.with_type_method).overall.mean
    untyped = wide.method(report.without_type_method).overall.mean
    assert typed < 0.5 * untyped, "a wide-body read as a B738 is placed at about half its range; the type input fixes it"
    for t in report.types:  # the check follows from the numbers it reports
        for b in t.bins:
            if b.ratio_to_single_type is not None:
                assert b.within_limit == (b.without_type_m <= FLEET_RATIO_LIMIT * b.single_type_m)
    output = with_fleet(nominal, report)
    write_output(out, output, models)
    assert read_report(out / "metrics.json").fleet == report
    text = (out / "report.md").read_text()
    assert "## Mixed fleet" in text and "| A359 (wide-body, 64.8 m) |" in text
    # reused: nothing is simulated or trained again
    again = run_fleet(models, REFERENCE, dataset, out, nominal, config.model_copy(update={"reuse": True}), trainer,
                      suite, reg)
    assert trained == [out / "runs" / "fleet"] and [t.methods for t in again.types] == [t.methods for t in report.types]
    # tracked and with the bound: the two box EKF rows, their check and the size-unknown bound beside each bin
    tracked = run_fleet(models, REFERENCE, dataset, out, nominal, config.model_copy(update={"reuse": True}), trainer,
                        suite.model_copy(update={"track": True, "bound": True}), reg)
    assert trained == [out / "runs" / "fleet"] and tracked.tracked_without_type_method is not None
    assert tracked.tracked_size_state is not None and "span-height" in tracked.tracked_size_state
    for t in tracked.types:
        assert t.method(tracked.tracked_without_type_method) is not None and t.method(tracked.tracked_with_type_method)
        for b in t.bins:
            if b.tracked_ratio is not None:
                assert b.tracked_within_limit == (b.tracked_without_type_m <= FLEET_RATIO_LIMIT * b.tracked_with_type_m)
            if b.bound_fleet_prior_m is not None:
                assert b.bound_fleet_prior_m >= b.bound_known_m
    checks = with_fleet(nominal, tracked).report.checks
    assert sum(c.name.startswith("mixed fleet") for c in checks) == 2
    assert report.tracked_without_type_method is None and report.types[0].bins[0].bound_known_m is None
    # another mix: the reused directory no longer matches, so it is flown and trained again
    other = FleetMix(types={"B738": 1.0, "E190": 1.0})
    third = run_fleet(models, REFERENCE, dataset, out, nominal, FleetConfig(mix=other, training=tiny, reuse=True),
                      trainer, suite, reg)
    assert len(trained) == 2 and [t.aircraft for t in third.types] == ["B738", "E190"]
    assert load_dataset(out / "fleet" / "data").manifest["fleet"] == other.types


def test_every_type_flies_each_scenario_once_per_type_and_validation_holds_out_whole_seeds(tmp_path, monkeypatch,
                                                                                           capsys):
    from towerkit.train.split import split_scenarios

    data = load_dataset(_generate(tmp_path / "every", fleet=TWO_TYPES, fleet_every_type=True, n_scenarios=10))
    ids = data.scenario_ids()
    assert len(ids) == 20 and ids[:2] == ["s00-a359", "s00-b738"]
    assert {data.aircraft_of(s) for s in ids if s.endswith("-a359")} == {"A359"}
    table = data.scenarios.set_index("scenario_id")
    assert table.loc["s03-a359", "seed"] == table.loc["s03-b738", "seed"]
    single = load_dataset(_generate(tmp_path / "b738", n_scenarios=10))
    a, b = data.truth[data.truth["scenario_id"] == "s03-b738"], single.truth[single.truth["scenario_id"] == "s03"]
    np.testing.assert_array_equal(a["along_m"].to_numpy(), b["along_m"].to_numpy())
    split = split_scenarios(data.scenarios, 2, seed=0)
    seeds = table["seed"]
    held = {int(seeds[s]) for s in split.val}
    assert len(held) == 2 and len(split.val) == 4, "both types of each held-out trajectory validate"
    assert not held & {int(seeds[s]) for s in split.train}
    code, _, err = towerkit(monkeypatch, capsys, "simulate", "--out", str(tmp_path / "x"), "--every-type")
    assert code == 2 and "--every-type needs --fleet" in err and not (tmp_path / "x").exists()
