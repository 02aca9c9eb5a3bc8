"""The README's new-airport walk at toy size, through the real CLI in-process: `airport new` -> `camera new` x2 ->
`simulate` -> `train` -> `bundle build` -> `run`, then `camera register` of a third camera on the trained model.
Everything is found from the working directory (no --root), as a user in their own project directory has it."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from towerkit.cli.main import app
from towerkit.descriptors.discovery import ENV_VAR

runner = CliRunner()
AIRPORT = ["airport", "new", "LSZH", "--name", "Zurich", "--runway", "14", "--threshold", "47.4822,8.5358,426",
           "--course", "137.2", "--length-m", "3300", "--geoid-undulation-m", "48", "--fap-nm", "8"]
CAM1 = ["camera", "new", "lszh-cam1", "--airport", "LSZH", "--runway", "14", "--at", "47.4800,8.5330,460",
        "--hfov", "20", "--aim-nm", "5"]
CAM2 = ["camera", "new", "lszh-cam2", "--airport", "LSZH", "--runway", "14", "--at", "47.4860,8.5400,455",
        "--fx", "5400", "--size", "1920x1080", "--aim-nm", "4"]


def cli(*args: str) -> str:
    result = runner.invoke(app, list(args), catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> Path:
    site = tmp_path_factory.mktemp("site")
    patch = pytest.MonkeyPatch()
    patch.chdir(site)
    patch.delenv(ENV_VAR, raising=False)
    patch.setenv("COLUMNS", "200")
    try:
        cli(*AIRPORT)
        cli(*CAM1)
        cli(*CAM2)
        cli("simulate", "--airport", "LSZH", "--runway", "14", "--scenarios", "6", "--max-seconds", "8", "--out", "data")
        train_output = cli("train", "--data", "data", "--out", "runs/lszh", "--epochs", "1", "--samples-per-epoch", "512",
                           "--val-scenarios", "1", "--threads", "1", "--batch-size", "128")
        (site / "train.log").write_text(train_output)
        cli("bundle", "build", "--model", "runs/lszh", "--out", "LSZH-14.tkb")
        truth = pd.read_csv("data/truth.csv")
        boxes = pd.read_csv("data/boxes.csv")
        last = boxes.scenario_id.iloc[-1]
        rows = boxes[(boxes.scenario_id == last) & (boxes.detected == 1)].merge(
            truth[truth.scenario_id == last][["scenario_id", "frame", "t_s"]], on=["scenario_id", "frame"])
        rows.assign(score=1.0)[["frame", "t_s", "camera_id", "x_px", "y_px", "w_px", "h_px", "score"]].to_csv(
            "boxes.csv", index=False)
        cli("run", "--bundle", "LSZH-14.tkb", "--detections", "boxes.csv", "--out", "tracks.csv")
        yield site
    finally:
        patch.undo()


def test_walk_writes_valid_descriptors_a_run_a_bundle_and_positions(walk: Path):
    airport = yaml.safe_load((walk / "airports/LSZH.yaml").read_text())
    assert airport["runways"][0]["approach"][0]["altitude_ft"] == pytest.approx(3994, abs=2)  # glide path at 8 NM
    camera = yaml.safe_load((walk / "cameras/LSZH/lszh-cam1.yaml").read_text())
    assert 300 < camera["orientation"]["azimuth_deg"] < 330 and 2 < camera["orientation"]["elevation_deg"] < 4
    carried = sorted(p.relative_to(walk / "runs/lszh/descriptors").as_posix()
                     for p in (walk / "runs/lszh/descriptors").rglob("*.yaml"))
    assert carried == ["airports/LSZH.yaml", "cameras/LSZH/lszh-cam1.yaml", "cameras/LSZH/lszh-cam2.yaml"]
    train_log = (walk / "train.log").read_text()
    assert "│ 2 NM " in train_log and "│ 10 NM " in train_log and "0-2" not in train_log  # one bin label everywhere
    tracks = pd.read_csv(walk / "tracks.csv")
    assert len(tracks) > 100 and tracks.lat_deg.between(47.4, 47.8).all() and tracks.lon_deg.between(8.2, 8.6).all()
    assert set(tracks.cameras.dropna()) >= {"lszh-cam1;lszh-cam2"}


def test_aim_point_lands_on_the_principal_point(walk: Path):
    out = runner.invoke(app, ["camera", "coverage", "lszh-cam2", "--json"])
    assert out.exit_code == 0, out.output
    rows = {r["dtt_nm"]: r for r in json.loads(out.output)["rows"]}
    assert rows[4.0]["x_px"] == pytest.approx(959.5, abs=0.05) and rows[4.0]["y_px"] == pytest.approx(539.5, abs=0.05)


def test_register_adds_a_camera_from_the_run_directory_alone(walk: Path, tmp_path: Path, monkeypatch):
    """`camera register` in a directory with no descriptor tree: the airport comes from the run's own copy."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(ENV_VAR, raising=False)
    (tmp_path / "airports").mkdir()  # an empty project: LSZH is known only from the run directory
    result = runner.invoke(app, [
        "camera", "register", "lszh-cam3", "--model", str(walk / "runs/lszh"), "--out", "runs/lszh-3",
        "--at", "47.4790,8.5410,450", "--hfov", "15", "--aim-nm", "6", "--data", str(walk / "data"),
        "--epochs", "1", "--threads", "1",
    ], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert (tmp_path / "cameras/LSZH/lszh-cam3.yaml").is_file()
    config = json.loads((tmp_path / "runs/lszh-3/config.json").read_text())
    assert [c["id"] for c in config["cameras"]] == ["lszh-cam1", "lszh-cam2", "lszh-cam3"]
    assert (tmp_path / "runs/lszh-3/descriptors/cameras/LSZH/lszh-cam3.yaml").is_file()
    assert (tmp_path / "runs/lszh-3/descriptors/cameras/LSZH/lszh-cam1.yaml").is_file()
    assert "usable range" in result.output
    # the added camera's model (whatever usable range the rule chose) bundles, verifies and runs (the walk's tree
    # for LSZH: this directory's tree names lszh-cam3 without its airport, which discovery refuses)
    cli("bundle", "build", "--model", "runs/lszh-3", "--out", "LSZH-14-3.tkb", "--root", str(walk))
    assert "FAILED" not in cli("bundle", "verify", "LSZH-14-3.tkb")
    chosen = json.loads((tmp_path / "LSZH-14-3.tkb/manifest.json").read_text())["cameras"][2]["min_box_width_px"]
    assert chosen == json.loads((tmp_path / "runs/lszh-3/config.json").read_text())["cameras"][2]["min_box_width_px"]
    cli("run", "--bundle", "LSZH-14-3.tkb", "--detections", str(walk / "boxes.csv"), "--out", "tracks-3.csv")
    tracks = pd.read_csv(tmp_path / "tracks-3.csv")
    assert len(tracks) > 100 and tracks.lat_deg.between(47.4, 47.8).all()


def test_list_show_and_inspect_speak_json(walk: Path, monkeypatch):
    monkeypatch.chdir(walk)
    monkeypatch.delenv(ENV_VAR, raising=False)
    shown = json.loads(cli("airport", "show", "LSZH", "--json"))
    assert shown["cameras"] == {"14": ["lszh-cam1", "lszh-cam2"]} and shown["found_by"] == "working directory"
    assert shown["airport"]["runways"][0]["threshold"]["lat_deg"] == 47.4822  # never cut
    listed = json.loads(cli("camera", "list", "--json"))
    assert [c["id"] for c in listed] == ["lszh-cam1", "lszh-cam2"] and listed[1]["intrinsics"]["fx_px"] == 5400.0
    inspected = json.loads(cli("bundle", "inspect", "LSZH-14.tkb", "--json"))
    assert [c["id"] for c in inspected["manifest"]["cameras"]] == ["lszh-cam1", "lszh-cam2"]
    assert inspected["detector"]["tiling"]["max_windows"] == 32
    detectors = json.loads(cli("detectors", "list", "--json"))
    assert {"contrast", "onnx-yolo", "oracle"} <= {d["name"] for d in detectors}


def test_a_bundle_refuses_an_unpackaged_module_callable_detector(walk: Path, monkeypatch):
    from towerkit.errors import BundleError

    monkeypatch.chdir(walk)
    result = runner.invoke(app, ["bundle", "build", "--model", "runs/lszh", "--out", "x.tkb", "--detector", "os:getcwd"])
    assert isinstance(result.exception, BundleError) and "needs an installed backend" in str(result.exception)
    assert not (walk / "x.tkb").exists()
