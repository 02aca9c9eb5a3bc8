"""Full training on a tiny dataset: run directory contents, learning, seed determinism, checkpoints, refusals."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from tests.train_synthetic_data import camera_with, write_dataset
from towerkit.descriptors import descriptor_sha256
from towerkit.errors import DataError, ModelMismatchError
from towerkit.model import NetworkConfig
from towerkit.train import PhaseConfig, TorchPositioner, TrainConfig, load_dataset, load_run, resolve_airport, train
from towerkit.train.history import COLUMNS

# One thread: on a shared 2-core machine tiny batches spend more time in OpenMP hand-offs than in maths.
FAST = TrainConfig(
    threads=1, batch_size=32, val_scenarios=1,
    calibration=PhaseConfig(epochs=4, lr=3e-3, warmup_epochs=0.0),
    estimator=PhaseConfig(epochs=12, lr=3e-3, warmup_epochs=0.0),
    finetune=PhaseConfig(epochs=2, lr=3e-4, warmup_epochs=0.0),
)
SMALL_NET = NetworkConfig(calibration_hidden=(32, 32), feature_dim=32, lstm_hidden=32)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("fit") / "data", seed=1)


@pytest.fixture(scope="module")
def run(data_dir: Path, tmp_path_factory, registry):
    dataset = load_dataset(data_dir)
    airport, runway = resolve_airport(dataset, registry)
    return train(dataset, airport, runway, tmp_path_factory.mktemp("fit") / "run", FAST, SMALL_NET)


def test_run_directory_records_what_the_model_is_for(run, data_dir: Path, wsss):
    files = {p.name for p in run.run_dir.iterdir()}
    assert {"model.safetensors", "config.json", "history.csv"} <= files
    config = json.loads((run.run_dir / "config.json").read_text())
    manifest = json.loads((data_dir / "manifest.json").read_text())
    assert [c["id"] for c in config["cameras"]] == ["wsss-cam1", "wsss-cam2"]
    assert {c["id"]: c["sha256"] for c in config["cameras"]} == {c["id"]: c["sha256"] for c in manifest["cameras"]}
    assert config["airport"]["icao"] == "WSSS" and config["airport"]["runway"] == "02L"
    assert config["airport"]["sha256"] == descriptor_sha256(wsss)
    assert config["weights_sha256"] == hashlib.sha256((run.run_dir / "model.safetensors").read_bytes()).hexdigest()
    assert config["with_height"] is False and config["network"]["lstm_hidden"] == SMALL_NET.lstm_hidden
    assert config["training"]["seed"] == 0 and config["towerkit_version"]
    assert set(config["normalisation"]["box_features"]) == {"wsss-cam1", "wsss-cam2"}
    split = config["dataset"]["split"]
    scenarios = pd.read_csv(data_dir / "scenarios.csv")
    assert sorted(split["test"]) == sorted(scenarios.loc[scenarios["split"] == "test", "scenario_id"])
    assert not set(split["train"]) & set(split["val"]) and len(split["val"]) == 1


def test_the_validation_split_seen_by_each_camera_alone_gives_the_one_view_sigma_table(run):
    """config.json's `val_one_view` pools every camera's validation detections estimated alone: one estimate per
    detected view, worse than the all-frames figure (range from the box width alone), and the track filters'
    seed table reads it as its one-view columns."""
    from towerkit.track.config import measurement_noise_from_metrics

    metrics = json.loads((run.run_dir / "config.json").read_text())["metrics"]
    one, both = metrics["val_one_view"], metrics["val"]
    assert [b["bin_nm"] for b in one["bins"]] == [b["bin_nm"] for b in both["bins"]]
    assert one["n"] > both["n"]  # frames both cameras saw count once per camera
    assert one["mean_error_m"] > both["mean_error_m"]
    noise = measurement_noise_from_metrics(metrics, scale=1.0)
    assert noise is not None and noise.has_one_view and noise.source.endswith("one view: metrics.val_one_view")
    assert all(o >= a for o, a in zip(noise.one_view_along_sigma_m, noise.along_sigma_m))
    assert noise.sigma_m(9.0, 2, views=1)[0] > noise.sigma_m(9.0, 2, views=2)[0] == noise.sigma_m(9.0, 2)[0]


def test_history_has_mape_curves_per_epoch_and_head(run):
    history = pd.read_csv(run.run_dir / "history.csv")
    assert list(history.columns[: len(COLUMNS)]) == list(COLUMNS)
    calibration = history[history["phase"] == "calibration"]
    assert set(calibration["head"]) == {"aux:wsss-cam1", "aux:wsss-cam2"}
    assert len(calibration) == 2 * FAST.calibration.epochs
    estimator = history[history["phase"] == "estimator"]
    assert list(estimator["epoch"]) == list(range(1, FAST.estimator.epochs + 1))
    for column in ("val_mape_lat_pct", "val_mape_lon_pct", "val_mean_error_m"):
        assert (history[column] > 0).all() and np.isfinite(history[column]).all()
    # warmup-free cosine schedule: the learning rate never rises within a phase
    assert (np.diff(estimator["lr"].to_numpy()) <= 0).all()


def test_training_beats_predicting_the_mean_position(run, data_dir: Path):
    dataset = load_dataset(data_dir)
    split = run.config.dataset["split"]
    train_frames = dataset.frames.of_scenarios(split["train"]).with_any_detection()
    test_frames = dataset.frames.of_scenarios(split["test"]).with_any_detection()
    mean = train_frames.runway_m[:, :2].mean(axis=0)
    constant_error = float(np.linalg.norm(test_frames.runway_m[:, :2] - mean, axis=1).mean())
    assert run.metrics["test"]["mean_error_m"] < 0.25 * constant_error
    phases = {p["name"]: p for p in run.metrics["phases"]}
    assert phases["finetune"]["best_score"] <= phases["finetune"]["initial_score"]  # fine-tune never makes val worse


def test_same_seed_gives_bit_identical_weights(data_dir: Path, tmp_path: Path, wsss):
    dataset = load_dataset(data_dir)
    config = FAST.model_copy(update={"calibration": PhaseConfig(epochs=1, lr=3e-3), "estimator": PhaseConfig(epochs=1, lr=2e-3),
                                     "finetune": PhaseConfig(epochs=1, lr=1e-4)})
    digests = []
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        result = train(dataset, wsss, "02L", tmp_path / name, config.model_copy(update={"seed": seed}), SMALL_NET)
        digests.append(hashlib.sha256((result.run_dir / "model.safetensors").read_bytes()).hexdigest())
    assert digests[0] == digests[1]
    assert digests[0] != digests[2]


def test_time_budget_stops_training(data_dir: Path, tmp_path: Path, wsss):
    config = FAST.model_copy(update={"max_minutes": 1e-4})
    result = train(load_dataset(data_dir), wsss, "02L", tmp_path / "quick", config, SMALL_NET)
    assert {p["stopped"] for p in result.metrics["phases"]} <= {"time budget", "skipped"}
    assert all(p["epochs_run"] <= 1 for p in result.metrics["phases"])


def test_checkpoint_round_trip_predicts_identically(run, data_dir: Path):
    frames = load_dataset(data_dir).frames.with_any_detection()
    boxes = torch.from_numpy(np.nan_to_num(frames.boxes_px, nan=0.0))
    detected = torch.from_numpy(frames.detected)
    loaded, config = load_run(run.run_dir)
    with torch.no_grad():
        used = loaded.usable(boxes, detected)
        assert torch.equal(loaded.estimate_m(boxes, used), run.model.estimate_m(boxes, used))
    assert config.camera_ids == run.model.camera_ids


def test_positioner_single_and_batch_agree(run, data_dir: Path, wsss):
    positioner = TorchPositioner.load(run.run_dir)
    frames = load_dataset(data_dir).frames.with_any_detection()
    batch = positioner.predict_frame_sets(frames)
    assert batch.runway_m.shape == (len(frames.frame), 2) and batch.up_m is None and batch.located.all()
    np.testing.assert_array_equal(batch.n_cameras, frames.detected.sum(axis=1))  # no usable range set: all used
    both = int(np.flatnonzero(frames.detected.all(axis=1))[0])
    boxes = {c: tuple(frames.boxes_px[both, i]) for i, c in enumerate(frames.camera_ids)}
    position = positioner.predict(boxes)
    assert position.cameras_used == ("wsss-cam1", "wsss-cam2") == batch[both].cameras_used and position.up_m is None
    assert position.along_m == pytest.approx(batch.along_m[both], abs=0.01)  # batch size changes float sums
    assert position.cross_m == pytest.approx(batch.cross_m[both], abs=0.01)
    one = positioner.predict({"wsss-cam1": boxes["wsss-cam1"], "wsss-cam2": None})
    assert one.cameras_used == ("wsss-cam1",)
    only_cam1 = positioner.predict_frame_sets(frames.take(np.array([both])), cameras=["wsss-cam1"])
    assert one.along_m == pytest.approx(float(only_cam1.along_m[0]), abs=0.01)
    assert positioner.frame.runway.designator == "02L"  # the frame its metres are in


def test_positioner_rejects_unknown_camera_and_empty_frame(run):
    positioner = TorchPositioner.load(run.run_dir)
    with pytest.raises(ModelMismatchError, match="no camera \\['cam-x'\\].*wsss-cam1"):
        positioner.predict({"cam-x": (1.0, 2.0, 3.0, 4.0)})
    nowhere = positioner.predict({"wsss-cam1": None})  # nobody saw it: a position that is not located
    assert not nowhere.located and nowhere.cameras_used == () and np.isnan(nowhere.along_m)
    with pytest.raises(DataError, match="w, h > 0"):
        positioner.predict({"wsss-cam1": (1.0, 2.0, 0.0, 4.0)})


def test_loading_for_other_cameras_or_airport_is_refused(run, registry, wsss):
    cam1, cam2 = registry.camera("wsss-cam1"), registry.camera("wsss-cam2")
    load_run(run.run_dir, cameras=[cam1, cam2], airport=wsss)  # its own: fine
    with pytest.raises(ModelMismatchError, match="model is for cameras \\['wsss-cam1', 'wsss-cam2'\\], not \\['wsss-cam1'\\]"):
        load_run(run.run_dir, cameras=[cam1])
    moved = camera_with("wsss-cam2", base_id="wsss-cam2", azimuth_deg=210.0)
    with pytest.raises(ModelMismatchError, match="\\['wsss-cam2'\\] differ from the ones the model was trained with"):
        TorchPositioner.load(run.run_dir, cameras=[cam1, moved])
    other_airport = wsss.model_copy(update={"geoid_undulation_m": 9.0})
    with pytest.raises(ModelMismatchError, match="airport WSSS descriptor differs"):
        load_run(run.run_dir, airport=other_airport)
    with pytest.raises(ModelMismatchError, match="model is for WSSS runway 02L, not EGLL$"):
        load_run(run.run_dir, airport=registry.airport("EGLL"))


def test_tampered_run_directories_are_refused(run, tmp_path: Path):
    swapped = tmp_path / "swapped"
    shutil.copytree(run.run_dir, swapped)
    blob = bytearray((swapped / "model.safetensors").read_bytes())
    blob[-1] ^= 0x01
    (swapped / "model.safetensors").write_bytes(bytes(blob))
    with pytest.raises(ModelMismatchError, match="do not belong to this config.json"):
        load_run(swapped)
    edited = tmp_path / "edited"
    shutil.copytree(run.run_dir, edited)
    config = json.loads((edited / "config.json").read_text())
    config["normalisation"]["target"]["std_m"] = [1.0, 1.0]
    (edited / "config.json").write_text(json.dumps(config))
    with pytest.raises(ModelMismatchError, match="normalisation constants differ"):
        load_run(edited)
    with pytest.raises(ModelMismatchError, match="not a towerkit run directory"):
        load_run(tmp_path / "nothing")


def test_with_height_predicts_height_above_the_threshold(data_dir: Path, tmp_path: Path, wsss):
    config = FAST.model_copy(update={"finetune": PhaseConfig(epochs=1, lr=1e-4), "virtual_camera": 0.3})
    result = train(load_dataset(data_dir), wsss, "02L", tmp_path / "h", config, SMALL_NET.model_copy(update={"with_height": True}))
    positioner = TorchPositioner.load(result.run_dir)
    frames = load_dataset(data_dir).frames.with_any_detection()
    batch = positioner.predict_frame_sets(frames)
    assert batch.with_height and batch.up_m is not None and positioner.with_height
    # better than assuming the mean height everywhere
    assert np.abs(batch.up_m - frames.runway_m[:, 2]).mean() < np.abs(frames.runway_m[:, 2] - frames.runway_m[:, 2].mean()).mean()
