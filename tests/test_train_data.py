"""Dataset directory reading, scenario split, observations CSV."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.train_synthetic_data import dataset_is_plausible, observations_csv, write_dataset
from towerkit.data import load_dataset
from towerkit.errors import DataError
from towerkit.geo import RunwayFrame
from towerkit.train.observations import block_roles, load_observations
from towerkit.train.split import split_scenarios


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("data") / "tiny", n_scenarios=4, fps=0.25, seed=3)


def test_fixture_dataset_is_plausible(data_dir: Path):
    assert dataset_is_plausible(data_dir)


def test_pivot_puts_each_detected_box_in_its_camera_slot(data_dir: Path):
    dataset = load_dataset(data_dir)
    frames = dataset.frames
    assert frames.camera_ids == ("wsss-cam1", "wsss-cam2")
    boxes = pd.read_csv(data_dir / "boxes.csv", dtype={"scenario_id": str})
    truth = pd.read_csv(data_dir / "truth.csv", dtype={"scenario_id": str})
    assert len(frames) == len(truth)
    for _, row in boxes.sample(40, random_state=0).iterrows():
        i = int(np.flatnonzero((frames.scenario_id == row["scenario_id"]) & (frames.frame == row["frame"]))[0])
        j = frames.camera_ids.index(row["camera_id"])
        assert frames.detected[i, j] == bool(row["detected"])
        if row["detected"]:
            np.testing.assert_allclose(frames.boxes_px[i, j], row[["x_px", "y_px", "w_px", "h_px"]].astype(float), rtol=1e-6)
        else:
            assert np.isnan(frames.boxes_px[i, j]).all()
    truth_row = truth.iloc[7]
    k = int(np.flatnonzero((frames.scenario_id == truth_row["scenario_id"]) & (frames.frame == truth_row["frame"]))[0])
    np.testing.assert_allclose(frames.runway_m[k], truth_row[["along_m", "cross_m", "up_m"]].astype(float))
    assert frames.with_any_detection().detected.any(axis=1).all()


def test_select_cameras_adds_missing_slots(data_dir: Path):
    frames = load_dataset(data_dir).frames
    reslotted = frames.select_cameras(["wsss-cam2", "wsss-cam0"])
    assert reslotted.camera_ids == ("wsss-cam0", "wsss-cam2")
    assert not reslotted.detected[:, 0].any()
    np.testing.assert_array_equal(reslotted.detected[:, 1], frames.detected[:, 1])


@pytest.mark.parametrize(
    ("file", "change", "message"),
    [
        ("truth.csv", lambda t: t.drop(columns=["along_m"]), "missing \\['along_m'\\]"),
        ("boxes.csv", lambda t: t.assign(camera_id="cam-x"), "\\['cam-x'\\] are not in manifest.json"),
        ("scenarios.csv", lambda t: t.assign(split="holdout"), "split must be train or test"),
    ],
)
def test_malformed_files_raise_data_error_naming_the_file(data_dir: Path, tmp_path: Path, file, change, message):
    """The simulator's reader validates (one schema); training surfaces its one-line DataError."""
    broken = tmp_path / "broken"
    shutil.copytree(data_dir, broken)
    table = pd.read_csv(broken / file)
    change(table).to_csv(broken / file, index=False)
    with pytest.raises(DataError, match=message) as info:
        load_dataset(broken)
    assert file in str(info.value)


def test_missing_manifest_is_a_clear_error(tmp_path: Path):
    with pytest.raises(DataError, match="manifest.json: missing"):
        load_dataset(tmp_path)


def test_split_is_by_scenario_stratified_and_seeded():
    scenarios = pd.DataFrame({
        "scenario_id": [f"s{i:02d}" for i in range(25)],
        "split": ["test" if i % 5 == 4 else "train" for i in range(25)],
        "time_of_day": [("06:00", "08:00", "12:00", "17:00", "18:00")[i // 5] for i in range(25)],
    })
    split = split_scenarios(scenarios, 3, seed=0)
    assert len(split.train) == 17 and len(split.val) == 3 and len(split.test) == 5
    assert not set(split.train) & set(split.val) and not set(split.val) & set(split.test)
    times = scenarios.set_index("scenario_id").loc[list(split.val), "time_of_day"]
    assert times.nunique() == 3  # one validation scenario from three different times of day
    assert split_scenarios(scenarios, 3, seed=0) == split
    assert split_scenarios(scenarios, 3, seed=1) != split
    with pytest.raises(DataError, match="cannot hold out 20"):
        split_scenarios(scenarios, 20, seed=0)


def test_observations_csv_round_trip(data_dir: Path, tmp_path: Path, wsss):
    path = observations_csv(data_dir, tmp_path / "obs.csv", ("wsss-cam2",))
    frames = load_observations(path, RunwayFrame.of(wsss, "02L"))
    truth = pd.read_csv(data_dir / "truth.csv", dtype={"scenario_id": str})
    assert frames.camera_ids == ("wsss-cam2",)
    assert len(frames) == len(truth)
    order = np.lexsort((truth["frame"].to_numpy(), truth["scenario_id"].to_numpy()))
    np.testing.assert_allclose(frames.runway_m, truth[["along_m", "cross_m", "up_m"]].to_numpy()[order], atol=1e-3)
    roles = block_roles(frames)
    assert set(roles) == {"train", "val", "test"}
    assert 0.15 < np.mean(roles == "test") < 0.25


def test_observations_csv_errors(tmp_path: Path, wsss):
    frame = RunwayFrame.of(wsss, "02L")
    path = tmp_path / "obs.csv"
    pd.DataFrame({"frame": [1], "camera_id": ["c"]}).to_csv(path, index=False)
    with pytest.raises(DataError, match="missing columns"):
        load_observations(path, frame)
    row = {"frame": 1, "t_s": 0.0, "camera_id": "c", "x_px": 1.0, "y_px": None, "w_px": 3.0, "h_px": 2.0,
           "lat_deg": 1.3, "lon_deg": 103.9, "h_ell_m": 100.0}
    pd.DataFrame([row]).to_csv(path, index=False)
    with pytest.raises(DataError, match="row 2: give all of x_px..h_px or none"):
        load_observations(path, frame)
