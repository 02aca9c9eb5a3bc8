"""towerkit.data, the one dataset layer: the pivot's own checks, training and evaluation reading the same frame-sets,
camera selection and addition, and write_dataset round-tripping through load_dataset."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.train_synthetic_data import write_dataset
from towerkit.data import BOX_COLUMNS, SCENARIO_COLUMNS, TRUTH_COLUMNS, load_dataset, pivot_boxes, write_dataset as write_tables
from towerkit.errors import DataError
from towerkit.evaluate import eval_set_of, load_eval_set


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("data") / "tiny", n_scenarios=4, fps=0.25, seed=5)


def _rewrite_boxes(src: Path, dst: Path, edit) -> Path:  # type: ignore[no-untyped-def]
    shutil.copytree(src, dst)
    boxes = pd.read_csv(dst / "boxes.csv", dtype={"scenario_id": str, "camera_id": str})
    edit(boxes).to_csv(dst / "boxes.csv", index=False, float_format="%.4f")
    return dst


def test_training_and_evaluation_read_the_same_frame_sets(data_dir):
    dataset = load_dataset(data_dir)
    frames = dataset.frames
    samples, loaded = load_eval_set(data_dir, split=None)
    assert loaded.root == dataset.root and samples.camera_ids == frames.camera_ids == ("wsss-cam1", "wsss-cam2")
    np.testing.assert_array_equal(samples.scenario_id, frames.scenario_id)
    np.testing.assert_array_equal(samples.frame, frames.frame)
    np.testing.assert_array_equal(samples.detected, frames.detected)
    np.testing.assert_array_equal(samples.boxes_px.astype(np.float32), frames.boxes_px)  # float64 for evaluation
    assert samples.boxes_px.dtype == np.float64 and frames.boxes_px.dtype == np.float32
    np.testing.assert_array_equal(samples.runway_m, frames.runway_m)
    test = eval_set_of(dataset, "test")
    assert set(test.scenario_id) == set(dataset.scenario_ids("test")) and len(test) < len(samples)
    with pytest.raises(DataError, match="no scenario has split 'holdout'"):
        eval_set_of(dataset, "holdout")


def test_pivot_slots_true_boxes_for_every_row_and_detections_only_where_detected(data_dir):
    dataset = load_dataset(data_dir)
    boxes = dataset.boxes.sample(30, random_state=1)
    keys = dataset.frame_keys
    for _, row in boxes.iterrows():
        i = int(np.flatnonzero((keys["scenario_id"] == row["scenario_id"]) & (keys["frame"] == row["frame"]))[0])
        j = dataset.camera_ids.index(row["camera_id"])
        true = row[["true_x_px", "true_y_px", "true_w_px", "true_h_px"]].to_numpy(np.float64)
        np.testing.assert_array_equal(dataset.slots.true_boxes_px[i, j], true)
        assert dataset.slots.visible[i, j] == bool(row["visible"]) and dataset.slots.detected[i, j] == bool(row["detected"])
        assert np.isnan(dataset.slots.boxes_px[i, j]).all() != bool(row["detected"])
    only = pivot_boxes(dataset.boxes, keys, ["wsss-cam2"])  # other cameras' rows are not in the slots
    np.testing.assert_array_equal(only.detected[:, 0], dataset.slots.detected[:, 1])


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda b: b.assign(frame=np.where(np.arange(len(b)) == 3, 999, b["frame"])), "frame 999 has no truth row"),
        (lambda b: pd.concat([b.iloc[:1], b.iloc[:-1]], ignore_index=True), "camera wsss-cam1 has more than one row"),
    ],
)
def test_box_rows_must_match_the_truth_rows_once_per_camera(data_dir, tmp_path, edit, message):
    broken = _rewrite_boxes(data_dir, tmp_path / "broken", edit)
    with pytest.raises(DataError, match=message) as info:
        load_dataset(broken)
    assert "boxes.csv" in str(info.value) and len(str(info.value).splitlines()) == 1


def test_select_and_add_cameras(data_dir):
    dataset = load_dataset(data_dir)
    one = dataset.select_cameras(["wsss-cam2"])
    assert one.camera_ids == ("wsss-cam2",) and set(one.boxes["camera_id"]) == {"wsss-cam2"}
    np.testing.assert_array_equal(one.frames.boxes_px[:, 0], dataset.frames.boxes_px[:, 1])
    record = next(c for c in dataset.manifest["cameras"] if c["id"] == "wsss-cam1")
    back = one.with_camera(record, dataset.boxes[dataset.boxes["camera_id"] == "wsss-cam1"])
    assert back.camera_ids == dataset.camera_ids
    np.testing.assert_array_equal(back.frames.boxes_px, dataset.frames.boxes_px)
    with pytest.raises(DataError, match="already in the dataset"):
        back.with_camera(record, dataset.boxes.iloc[:0])
    with pytest.raises(DataError, match=r"no cameras \['wsss-cam7'\]"):
        dataset.select_cameras(["wsss-cam7"])


def test_write_dataset_round_trips_and_refuses_a_bad_manifest(data_dir, tmp_path):
    dataset = load_dataset(data_dir)
    columns = {name: {c: table[c].to_numpy() for c in schema}
               for name, table, schema in (("scenarios", dataset.scenarios, SCENARIO_COLUMNS),
                                           ("truth", dataset.truth, TRUTH_COLUMNS), ("boxes", dataset.boxes, BOX_COLUMNS))}
    fields = {k: v for k, v in dataset.manifest.items() if k not in ("schema_version", "rows")}
    rows = write_tables(tmp_path / "copy", fields, columns["scenarios"], columns["truth"], columns["boxes"])
    assert rows == dataset.manifest["rows"]
    for name in ("manifest.json", "scenarios.csv", "truth.csv", "boxes.csv"):
        assert (tmp_path / "copy" / name).read_bytes() == (data_dir / name).read_bytes(), name
    with pytest.raises(DataError, match="missing fields \\['fps'\\]"):
        write_tables(tmp_path / "bad", {k: v for k, v in fields.items() if k != "fps"}, columns["scenarios"],
                     columns["truth"], columns["boxes"])
    assert not (tmp_path / "bad").exists()  # checked before anything is written
