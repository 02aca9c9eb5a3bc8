"""Box-level datasets: the scenario grid and split, the directory format, byte-identical reruns, boxes reproduced from
truth.csv by an independent route, validation errors, a camera added later, and videos from a dataset."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from towerkit.camera import CameraModel
from towerkit.data import BOX_COLUMNS, SCENARIO_COLUMNS, TRUTH_COLUMNS, load_dataset, quantise_values
from towerkit.errors import DataError
from towerkit.sim.flight.aircraft import aircraft_type
from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset, observe_new_camera, stored_trajectory
from towerkit.sim.flight.scenarios import PAPER_TIMES_OF_DAY, scenario_grid

from .sim_helpers import independent_boxes, small_camera

SMALL = DatasetConfig(n_scenarios=10, seed=3, max_seconds=1.0)
FILES = ("manifest.json", "scenarios.csv", "truth.csv", "boxes.csv")


@pytest.fixture(scope="module")
def cameras(registry):
    # the paper's two cameras (docs/ARCHITECTURE.md); wsss-cam3 is the camera added later
    return [registry.camera("wsss-cam1"), registry.camera("wsss-cam2")]


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory, wsss, cameras) -> Path:
    out = tmp_path_factory.mktemp("data") / "wsss"
    generate_dataset(wsss, "02L", cameras, SMALL, out)
    return out


def test_paper_grid_splits_by_scenario_one_test_per_time_of_day():
    grid = scenario_grid(25, 0)
    assert [s.scenario_id for s in grid] == [f"s{i:02d}" for i in range(25)]
    assert sum(s.split == "test" for s in grid) == 5
    for time in PAPER_TIMES_OF_DAY:
        group = [s for s in grid if s.time_of_day == time]
        assert len(group) == 5 and sum(s.split == "test" for s in group) == 1
    assert len({s.seed for s in grid}) == 25
    assert grid == scenario_grid(25, 0)
    other = scenario_grid(25, 1)
    assert {s.seed for s in other}.isdisjoint({s.seed for s in grid})
    assert [s.split for s in scenario_grid(5, 0)] == ["train"] * 5  # a time with one scenario keeps it for training


def test_directory_follows_the_architecture_schema(small_dataset, cameras):
    assert sorted(p.name for p in small_dataset.iterdir()) == sorted(FILES)
    for name, columns in (("scenarios.csv", SCENARIO_COLUMNS), ("truth.csv", TRUTH_COLUMNS), ("boxes.csv", BOX_COLUMNS)):
        header = (small_dataset / name).read_text().splitlines()[0]
        assert header == ",".join(columns)
    manifest = json.loads((small_dataset / "manifest.json").read_text())
    assert manifest["airport"] == "WSSS" and manifest["runway"] == "02L" and manifest["aircraft_type"] == "B738"
    assert manifest["fps"] == 30.0 and manifest["seed"] == 3 and manifest["n_scenarios"] == 10
    assert [c["id"] for c in manifest["cameras"]] == [c.id for c in cameras]
    assert all(len(c["sha256"]) == 64 and c["width_px"] == 1920 for c in manifest["cameras"])
    dataset = load_dataset(small_dataset)
    assert manifest["rows"] == {"scenarios": 10, "truth": 300, "boxes": 600}
    assert (dataset.scenarios["n_samples"] == 30).all()
    assert set(dataset.scenarios["split"]) == {"train", "test"} and (dataset.scenarios["split"] == "test").sum() == 5
    detected = dataset.boxes[dataset.boxes["detected"] == 1]
    assert (dataset.boxes.loc[dataset.boxes["detected"] == 1, "visible"] == 1).all()
    assert 0.6 < len(detected) / len(dataset.boxes) < 1.0
    assert dataset.boxes.loc[dataset.boxes["detected"] == 0, "x_px"].isna().all()


def test_same_seed_gives_byte_identical_files(tmp_path, wsss, cameras, small_dataset):
    generate_dataset(wsss, "02L", cameras, SMALL, tmp_path / "again")
    for name in FILES:
        assert (tmp_path / "again" / name).read_bytes() == (small_dataset / name).read_bytes(), name
    generate_dataset(wsss, "02L", cameras, SMALL.model_copy(update={"seed": 4}), tmp_path / "other")
    assert (tmp_path / "other" / "truth.csv").read_bytes() != (small_dataset / "truth.csv").read_bytes()


def test_truth_csv_reproduces_the_stored_boxes(small_dataset, registry, wsss):
    """The box-centre convention, recomputed from truth.csv by another route: every mesh vertex through pyproj
    (aircraft ENU -> WGS84 -> camera), cv2.projectPoints, then the centre of the tight box of the projected vertices."""
    truth = pd.read_csv(small_dataset / "truth.csv", dtype={"scenario_id": str})
    boxes = pd.read_csv(small_dataset / "boxes.csv", dtype={"scenario_id": str, "camera_id": str})
    vertices = np.asarray(aircraft_type("B738").mesh()[0])
    rows = truth.iloc[::7]
    for camera_id in ("wsss-cam1", "wsss-cam2"):
        camera = CameraModel.from_descriptor(registry.camera(camera_id), wsss)
        expected = independent_boxes(*(rows[c].to_numpy() for c in ("lat_deg", "lon_deg", "h_ell_m", "heading_deg", "pitch_deg", "bank_deg")), vertices, camera)
        stored = rows[["scenario_id", "frame"]].merge(boxes[boxes["camera_id"] == camera_id], on=["scenario_id", "frame"])
        assert len(stored) == len(rows)
        np.testing.assert_allclose(stored[["true_x_px", "true_y_px"]].to_numpy(), expected[:, :2], atol=0.01)
        np.testing.assert_allclose(stored[["true_w_px", "true_h_px"]].to_numpy(), expected[:, 2:], atol=0.01)


def test_a_camera_added_later_sees_what_the_dataset_would_have_held(tmp_path, wsss, cameras, small_dataset):
    cam1, cam2 = cameras
    generate_dataset(wsss, "02L", [cam1], SMALL, tmp_path / "one")
    added = observe_new_camera(tmp_path / "one", cam2, wsss)
    full = load_dataset(small_dataset).boxes
    expected = full[full["camera_id"] == cam2.id].reset_index(drop=True)
    assert list(added.columns) == list(BOX_COLUMNS) and len(added) == len(expected)
    for name in ("scenario_id", "frame", "camera_id", "visible", "detected"):
        assert added[name].tolist() == expected[name].tolist(), name
    for name in ("true_x_px", "true_y_px", "true_w_px", "true_h_px", "x_px", "y_px", "w_px", "h_px"):
        np.testing.assert_array_equal(quantise_values(added[name].to_numpy(), 4), expected[name].to_numpy())
    other = observe_new_camera(tmp_path / "one", cam2, wsss, seed=99)
    np.testing.assert_array_equal(other["true_x_px"], added["true_x_px"])
    assert not np.array_equal(other["x_px"].to_numpy(), added["x_px"].to_numpy(), equal_nan=True)
    with pytest.raises(DataError, match="already in the dataset"):
        observe_new_camera(tmp_path / "one", cam1, wsss)


def _corrupt(src: Path, dst: Path, name: str, edit) -> Path:  # type: ignore[no-untyped-def]
    shutil.copytree(src, dst)
    path = dst / name
    path.write_text(edit(path.read_text()))
    return dst


@pytest.mark.parametrize(
    ("name", "edit", "message"),
    [
        ("manifest.json", lambda t: t.replace('"schema_version": 1', '"schema_version": 9'), "schema_version must be 1"),
        ("truth.csv", lambda t: t.replace("lat_deg", "latitude", 1), r"columns must be .*missing \['lat_deg'\]"),
        ("truth.csv", lambda t: "\n".join(t.splitlines()[:-1]) + "\n", "has 299 rows, manifest.json says 300"),
        ("boxes.csv", lambda t: t.replace(",wsss-cam2,1,", ",wsss-cam2,7,", 1), "visible must be 0 or 1"),
        ("boxes.csv", lambda t: t.replace("wsss-cam2", "wsss-cam9", 1), r"camera ids \['wsss-cam9'\] are not in manifest"),
        ("scenarios.csv", lambda t: t.replace(",test,", ",validation,", 1), "split must be train or test"),
        ("manifest.json", lambda t: "{", "not valid JSON"),
    ],
)
def test_broken_datasets_fail_with_one_clear_line(tmp_path, small_dataset, name, edit, message):
    broken = _corrupt(small_dataset, tmp_path / "broken", name, edit)
    with pytest.raises(DataError, match=message) as error:
        load_dataset(broken)
    assert len(str(error.value).splitlines()) == 1


def test_missing_pieces(tmp_path, small_dataset, wsss, cameras):
    with pytest.raises(DataError, match="not a directory"):
        load_dataset(tmp_path / "nothing")
    partial = tmp_path / "partial"
    shutil.copytree(small_dataset, partial)
    (partial / "boxes.csv").unlink()
    with pytest.raises(DataError, match="boxes.csv: missing"):
        load_dataset(partial)
    (partial / "manifest.json").unlink()
    with pytest.raises(DataError, match="manifest.json: missing"):
        load_dataset(partial)
    with pytest.raises(DataError, match="another airport"):
        generate_dataset(wsss, "02L", [c.model_copy(update={"airport": "EGLL"}) for c in cameras], SMALL, tmp_path / "x")


def test_dataset_trajectory_is_the_projected_truth(small_dataset, registry, wsss):
    from towerkit.sim.observation.observe import observe_boxes

    dataset = load_dataset(small_dataset)
    trajectory = stored_trajectory(dataset, "s01")
    assert len(trajectory) == 30 and trajectory.t_s[1] == 1.0 / 30.0
    boxes, visible = observe_boxes(trajectory, CameraModel.from_descriptor(registry.camera("wsss-cam2"), wsss), aircraft_type("B738"))
    stored = dataset.boxes[(dataset.boxes["scenario_id"] == "s01") & (dataset.boxes["camera_id"] == "wsss-cam2")]
    np.testing.assert_array_equal(quantise_values(boxes, 4), stored[["true_x_px", "true_y_px", "true_w_px", "true_h_px"]].to_numpy())
    with pytest.raises(DataError, match="no scenario 's99'"):
        stored_trajectory(dataset, "s99")


def test_videos_render_from_the_dataset(tmp_path, wsss, cameras):
    import cv2

    from towerkit.sim.rendering.dataset_video import render_dataset_videos

    small = [small_camera(c, scale=1 / 6) for c in cameras]  # 320 x 180 (video codecs want even sizes)
    config = DatasetConfig(n_scenarios=2, seed=0, max_seconds=0.2)
    generate_dataset(wsss, "02L", small, config, tmp_path / "d")
    result = render_dataset_videos(tmp_path / "d", wsss, small)
    assert result.frames == {"s00": 6, "s01": 6}
    for scenario_id, videos in result.videos.items():
        assert sorted(videos) == [c.id for c in small]
        for camera in small:
            capture = cv2.VideoCapture(str(videos[camera.id]))
            count = 0
            while True:
                ok, frame = capture.read()
                if not ok:
                    break
                count += 1
                assert frame.shape[:2] == (camera.intrinsics.height_px, camera.intrinsics.width_px)
            capture.release()
            assert count == 6, scenario_id
    with pytest.raises(DataError, match="render with the dataset's cameras"):
        render_dataset_videos(tmp_path / "d", wsss, cameras)
