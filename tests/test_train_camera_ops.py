"""Add / remove a camera: only the new calibration net + aux head change; everything else stays bit-identical."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from safetensors.torch import load_file

from tests.test_train_fit import FAST, SMALL_NET
from tests.train_synthetic_data import camera_with, observations_csv, write_dataset
from towerkit.errors import DataError, ModelMismatchError
from towerkit.train.camera_ops import with_simulated_camera
from towerkit.train import AddCameraConfig, PhaseConfig, TorchPositioner, add_camera, load_dataset, load_run, remove_camera, train

NEW_ID = "wsss-cam0"
PAPER_NET = SMALL_NET.model_copy(update={"anchor": "none"})
QUICK_ADD = AddCameraConfig(threads=1, batch_size=32, val_scenarios=1, samples_per_epoch=None,
                            phase=PhaseConfig(epochs=4, lr=3e-3, warmup_epochs=0.0, patience=4),
                            calibration=PhaseConfig(epochs=2, lr=3e-3, warmup_epochs=0.0, patience=2))


@pytest.fixture(scope="module")
def new_camera():
    """A third camera between the two WSSS cameras, looking down the same approach."""
    return camera_with(NEW_ID, base_id="wsss-cam1", lat_deg=1.357, lon_deg=103.9865, height_m=60.0, azimuth_deg=208.0)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory, new_camera) -> Path:
    return write_dataset(tmp_path_factory.mktemp("cams") / "data", seed=2, extra_cameras=(new_camera,))


@pytest.fixture(scope="module")
def base_run(data_dir: Path, tmp_path_factory, wsss) -> Path:
    """A two-camera model trained on the dataset without the new camera's boxes."""
    two = load_dataset(data_dir).select_cameras(["wsss-cam1", "wsss-cam2"])
    out = tmp_path_factory.mktemp("cams") / "base"
    train(two, wsss, "02L", out, FAST, PAPER_NET)  # the paper's network: its new camera starts untrained
    return out


@pytest.fixture(scope="module")
def added(base_run: Path, data_dir: Path, new_camera, tmp_path_factory):
    return add_camera(base_run, new_camera, data_dir, tmp_path_factory.mktemp("cams") / "added", QUICK_ADD)


def _frozen(name: str) -> bool:
    return not name.startswith((f"calibration.{NEW_ID}.", f"aux.{NEW_ID}."))


def test_add_camera_leaves_every_other_tensor_bit_identical(base_run: Path, added):
    before = load_file(base_run / "model.safetensors")
    after = load_file(added.run_dir / "model.safetensors")
    assert set(before) == {name for name in after if _frozen(name)}
    for name, tensor in before.items():
        assert after[name].dtype == tensor.dtype and after[name].numpy().tobytes() == tensor.numpy().tobytes(), name
    new_tensors = [name for name in after if not _frozen(name)]
    assert any(name.endswith("mlp.0.weight") for name in new_tensors)
    assert added.phase.epochs_run >= 1


def test_add_camera_trains_the_new_camera(added, base_run: Path, data_dir: Path):
    alone = added.camera_alone
    assert alone["n"] > 0 and added.with_camera["n"] == added.without_camera["n"] > 0
    frames = load_dataset(data_dir).frames
    config = load_run(base_run)[1]
    test = frames.of_scenarios(config.dataset["split"]["test"]).with_any_detection()
    mean = frames.of_scenarios(config.dataset["split"]["train"]).runway_m[:, :2].mean(axis=0)
    constant_error = float(np.linalg.norm(test.runway_m[:, :2] - mean, axis=1).mean())
    assert alone["mean_error_m"] < 0.5 * constant_error  # the new camera alone, through the frozen estimator
    rows = [row for row in added.phase.history if row["head"] == f"estimator:{NEW_ID}"]
    assert rows[0]["epoch"] == 0  # the untrained new calibration net, scored before training
    assert min(r["val_mean_error_m"] for r in rows[1:]) < 0.5 * rows[0]["val_mean_error_m"]
    losses = [row["train_loss"] for row in added.phase.history if row["head"] == "estimator" and row["epoch"] > 0]
    assert losses[-1] < losses[0]
    history = pd.read_csv(added.run_dir / "history.csv")
    assert {"calibration", "estimator", f"add {NEW_ID}"} <= set(history["phase"])
    assert set(history.loc[history["phase"] == f"add {NEW_ID}", "head"]) == {"estimator", f"estimator:{NEW_ID}"}
    config = json.loads((added.run_dir / "config.json").read_text())
    assert [c["id"] for c in config["cameras"]] == [NEW_ID, "wsss-cam1", "wsss-cam2"]
    assert config["lineage"][-1].startswith(f"added camera {NEW_ID}")
    # the one-view sigma table is rescored with the new camera's views pooled in (validation split)
    parent_one_view = json.loads((base_run / "config.json").read_text())["metrics"]["val_one_view"]
    assert config["metrics"]["val_one_view"]["n"] > parent_one_view["n"]
    report = config["metrics"]["add_camera"][NEW_ID]
    assert set(report) == {
        "without_camera", "with_camera", "with_camera_all_frames", "camera_alone", "min_box_width_px", "stages",
        "seconds",
    }
    # The paper's network reads the learned features: both stages ran, and the record says what each did.
    assert [stage["name"] for stage in report["stages"]] == [f"calibrate {NEW_ID}", f"add {NEW_ID}"]
    assert report["stages"][1]["epochs_run"] == added.phase.epochs_run >= 1
    assert 0.0 < report["seconds"] <= added.seconds
    assert load_run(base_run)[0].estimator.reads_learned_features  # why stage 2 ran
    positioner = TorchPositioner.load(added.run_dir)
    assert positioner.camera_ids == (NEW_ID, "wsss-cam1", "wsss-cam2")
    # The usable range chosen on validation frames is one of the candidates and travels with the checkpoint.
    assert added.min_box_width_px in QUICK_ADD.min_box_width_candidates_px
    record = next(c for c in config["cameras"] if c["id"] == NEW_ID)
    assert record["min_box_width_px"] == added.min_box_width_px
    assert positioner.model.cameras[0].min_box_width_px == added.min_box_width_px


def test_add_camera_from_observations_csv(base_run: Path, data_dir: Path, new_camera, tmp_path: Path):
    path = observations_csv(data_dir, tmp_path / "obs.csv", (NEW_ID, "wsss-cam1", "wsss-cam2"))
    result = add_camera(base_run, new_camera, path, tmp_path / "from_csv", QUICK_ADD)
    assert result.camera_alone["n"] > 0 and result.without_camera["n"] > 0
    before = load_file(base_run / "model.safetensors")
    after = load_file(result.run_dir / "model.safetensors")
    assert all(np.array_equal(after[name].numpy(), tensor.numpy()) for name, tensor in before.items())


def test_add_camera_simulates_the_new_camera_for_a_dataset_without_it(base_run: Path, data_dir: Path, new_camera,
                                                                     tmp_path: Path, wsss):
    two = tmp_path / "two-cameras"
    write_dataset(two, seed=2)  # same scenarios, no boxes for the new camera: the simulator observes it from truth
    result = add_camera(base_run, new_camera, two, tmp_path / "simulated", QUICK_ADD)
    assert result.camera_alone["n"] > 0 and result.without_camera["n"] > 0
    # the simulator's re-observation equals the boxes it wrote when the camera was in the dataset (CSV: 4 decimals)
    simulated = with_simulated_camera(load_dataset(two), new_camera, wsss).frames
    recorded = load_dataset(data_dir).frames
    assert simulated.camera_ids == recorded.camera_ids
    np.testing.assert_array_equal(simulated.detected, recorded.detected)
    np.testing.assert_allclose(simulated.boxes_px, recorded.boxes_px, atol=1e-4)


def test_add_camera_refuses_mismatches(base_run: Path, data_dir: Path, new_camera, tmp_path: Path, registry):
    with pytest.raises(ModelMismatchError, match="already has camera 'wsss-cam1'"):
        add_camera(base_run, registry.camera("wsss-cam1"), data_dir, tmp_path / "x", QUICK_ADD)
    changed = new_camera.model_copy(update={"fps": 25.0})
    with pytest.raises(ModelMismatchError, match=f"dataset camera {NEW_ID} was simulated from a different descriptor"):
        add_camera(base_run, changed, data_dir, tmp_path / "x", QUICK_ADD)
    with pytest.raises(DataError, match="no rows for camera wsss-cam9"):
        add_camera(base_run, camera_with("wsss-cam9"), observations_csv(data_dir, tmp_path / "o.csv", ("wsss-cam1",)),
                   tmp_path / "x", QUICK_ADD)
    egll = new_camera.model_copy(update={"airport": "EGLL", "runway": "27L"})
    with pytest.raises(ModelMismatchError, match="watches EGLL 27L, the model WSSS 02L"):
        add_camera(base_run, egll, data_dir, tmp_path / "x", QUICK_ADD)
    assert not (tmp_path / "x").exists()


def test_remove_camera_keeps_the_rest(added, tmp_path: Path):
    config = remove_camera(added.run_dir, "wsss-cam2", tmp_path / "removed")
    assert config.camera_ids == (NEW_ID, "wsss-cam1")
    before = load_file(added.run_dir / "model.safetensors")
    after = load_file(tmp_path / "removed" / "model.safetensors")
    assert set(after) == {name for name in before if ".wsss-cam2." not in name}
    assert all(np.array_equal(after[name].numpy(), before[name].numpy()) for name in after)
    model, _ = load_run(tmp_path / "removed")
    position = TorchPositioner.load(tmp_path / "removed").predict({"wsss-cam1": (900.0, 540.0, 9.0, 3.0)})
    assert position.cameras_used == ("wsss-cam1",) and model.camera_ids == (NEW_ID, "wsss-cam1")
    with pytest.raises(ModelMismatchError, match="no camera 'wsss-cam2'"):
        remove_camera(tmp_path / "removed", "wsss-cam2", tmp_path / "again")
    remove_camera(tmp_path / "removed", NEW_ID, tmp_path / "one")
    with pytest.raises(ModelMismatchError, match="only camera"):
        remove_camera(tmp_path / "one", "wsss-cam1", tmp_path / "none")


def test_chosen_usable_range_leaves_no_validation_bin_worse(added, base_run: Path, data_dir: Path):
    """The acceptance rule of add-camera's usable range, re-checked from the saved runs: on the validation frames
    the old cameras saw, the new model (with its chosen minimum box width) is no worse in any distance bin."""
    from towerkit.train.tensors import subset_rows
    from towerkit.train.validation import error_summary
    from towerkit.train.split import split_scenarios
    from towerkit.train.tensors import to_tensors

    old_model, _ = load_run(base_run)
    new_model, new_config = load_run(added.run_dir)
    dataset = load_dataset(data_dir)
    split = split_scenarios(dataset.scenarios, QUICK_ADD.val_scenarios, QUICK_ADD.seed)
    frames = dataset.frames.select_cameras(new_model.camera_ids)
    rows = np.isin(frames.scenario_id, list(split.val)) & frames.detected[:, 1:].any(axis=1)
    data = to_tensors(frames, new_model)
    common = subset_rows(data, rows)
    before = error_summary(old_model, to_tensors(common.frames.select_cameras(old_model.camera_ids), old_model), 4096)
    after = error_summary(new_model, common, 4096)
    assert new_model.cameras[0].min_box_width_px == added.min_box_width_px
    for old_bin, new_bin in zip(before["bins"], after["bins"]):
        if old_bin["n"]:
            assert new_bin["euclidean_m_mean"] <= old_bin["euclidean_m_mean"] + 1e-6, (old_bin, new_bin)


class PhaseClock:
    """A Reporter recording each phase's wall time, to show where an add-camera run spends it."""

    def __init__(self) -> None:
        import time

        self.clock = time.perf_counter
        self.phases: list[tuple[str, float, float]] = []

    def start_phase(self, name: str, epochs: int, steps_per_epoch: int) -> None:
        self.phases.append((name, self.clock(), float("nan")))

    def advance(self, steps: int = 1) -> None:
        return None

    def end_epoch(self, name: str, epoch: int, summary: dict) -> None:
        return None

    def end_phase(self, name: str) -> None:
        label, start, _ = self.phases[-1]
        self.phases[-1] = (label, start, self.clock())


def test_add_camera_progress_covers_all_of_its_time(base_run: Path, data_dir: Path, new_camera, tmp_path: Path):
    """Issue 14: `camera add` spent minutes outside any progress bar. Every stage is now a reported phase."""
    clock = PhaseClock()
    started = clock.clock()
    add_camera(base_run, new_camera, data_dir, tmp_path / "timed", QUICK_ADD, clock)
    total = clock.clock() - started
    names = [name for name, _, _ in clock.phases]
    assert names == ["read boxes", "prepare", f"calibrate {new_camera.id}", f"add {new_camera.id}", "usable range",
                     "score", "write run"]
    inside = sum(end - start for _, start, end in clock.phases)
    assert total - inside < 0.1 * total, (total, clock.phases)


def test_relative_model_skips_the_alignment_stage_it_cannot_use(data_dir: Path, new_camera, wsss, tmp_path):
    """Issue 15: a relative estimator reads no learned feature, so add-camera's stage 2 (the alignment to it) is
    skipped by default; the new camera positions through its geometry all the same, and stage 1 still trains its
    calibration net and aux head (Eq. 1). With estimator_alignment "always" the stage runs (next test)."""
    two = load_dataset(data_dir).select_cameras(["wsss-cam1", "wsss-cam2"])
    train(two, wsss, "02L", tmp_path / "base", FAST, SMALL_NET.model_copy(update={"anchor": "relative"}))
    base_model, _ = load_run(tmp_path / "base")
    assert not base_model.estimator.reads_learned_features
    result = add_camera(tmp_path / "base", new_camera, data_dir, tmp_path / "added", QUICK_ADD)
    assert result.phase.epochs_run == 0 and result.phase.stopped.startswith("skipped")
    assert result.calibration_phase is not None and result.calibration_phase.epochs_run >= 1
    history = pd.read_csv(result.run_dir / "history.csv")
    assert f"add {NEW_ID}" not in set(history["phase"]) and f"calibrate {NEW_ID}" in set(history["phase"])
    model, _ = load_run(result.run_dir)
    assert model.calibration[NEW_ID].geometry.pose_correction.abs().max() == 0.0  # nothing trained it
    assert result.with_camera["n"] > 0 and result.camera_alone["n"] > 0
    frames = load_dataset(data_dir).frames
    config = load_run(tmp_path / "base")[1]
    test = frames.of_scenarios(config.dataset["split"]["test"]).with_any_detection()
    mean = frames.of_scenarios(config.dataset["split"]["train"]).runway_m[:, :2].mean(axis=0)
    constant_error = float(np.linalg.norm(test.runway_m[:, :2] - mean, axis=1).mean())
    assert result.camera_alone["mean_error_m"] < 0.5 * constant_error
    stages = json.loads((result.run_dir / "config.json").read_text())["metrics"]["add_camera"][NEW_ID]["stages"]
    assert stages[1]["epochs_run"] == 0 and stages[1]["stopped"] == result.phase.stopped


def test_relative_model_positions_with_a_new_camera_before_its_network_trains(data_dir: Path, new_camera, wsss,
                                                                              tmp_path):
    """The default (relative) model reads a new camera's geometry from its descriptor: alone through the frozen
    estimator it is already far better than a constant at epoch 0, and with stage 2 forced add-camera fits its
    pose correction."""
    two = load_dataset(data_dir).select_cameras(["wsss-cam1", "wsss-cam2"])
    train(two, wsss, "02L", tmp_path / "base", FAST, SMALL_NET.model_copy(update={"anchor": "relative"}))
    always = QUICK_ADD.model_copy(update={"estimator_alignment": "always"})
    result = add_camera(tmp_path / "base", new_camera, data_dir, tmp_path / "added", always)
    frames = load_dataset(data_dir).frames
    config = load_run(tmp_path / "base")[1]
    test = frames.of_scenarios(config.dataset["split"]["test"]).with_any_detection()
    mean = frames.of_scenarios(config.dataset["split"]["train"]).runway_m[:, :2].mean(axis=0)
    constant_error = float(np.linalg.norm(test.runway_m[:, :2] - mean, axis=1).mean())
    rows = [row for row in result.phase.history if row["head"] == f"estimator:{NEW_ID}"]
    assert rows[0]["epoch"] == 0 and rows[0]["val_mean_error_m"] < 0.5 * constant_error
    model, _ = load_run(result.run_dir)
    assert model.calibration[NEW_ID].geometry.pose_correction.abs().max() > 0.0  # trained by add-camera
    for camera_id in ("wsss-cam1", "wsss-cam2"):  # the others' corrections stay at zero (frozen)
        assert model.calibration[camera_id].geometry.pose_correction.abs().max() == 0.0


def test_benchmark_budget_reads_what_each_add_camera_stage_ran(added):
    """The benchmark's `runs[]` budget of an add-camera run comes from the stages it recorded (issue 15: stage 2
    may be skipped), not from the planned epochs."""
    from towerkit.workflows.benchmark import run_budget

    budget = run_budget(added.run_dir)["add_camera"][NEW_ID]
    assert budget["planned"] is False
    assert budget["stage1_frame_sets"] == added.calibration_phase.epochs_run * QUICK_ADD.calibration_samples_per_epoch
    assert budget["stopped"] == [added.calibration_phase.stopped, added.phase.stopped]
    assert 0.0 < budget["seconds"] <= added.seconds
