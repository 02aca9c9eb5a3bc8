"""`towerkit train` and the camera add / remove command functions."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import typer
import yaml
from typer.testing import CliRunner

from tests.test_train_camera_ops import NEW_ID
from tests.train_synthetic_data import camera_with, write_dataset
from towerkit.cli import train as train_cli
from towerkit.cli.main import app

runner = CliRunner()


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("cli") / "data", seed=4)


@pytest.fixture(scope="module")
def run_dir(data_dir: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "run"
    result = runner.invoke(app, [
        "train", "--data", str(data_dir), "--out", str(out), "--epochs", "6", "--batch-size", "64", "--threads", "1",
        "--val-scenarios", "1", "--seed", "3",
    ])
    assert result.exit_code == 0, result.output
    assert "test scenarios" in result.output and "estimator:" in result.output
    return out


def test_train_command_writes_a_run(run_dir: Path):
    config = json.loads((run_dir / "config.json").read_text())
    assert config["training"]["seed"] == 3 and config["training"]["estimator"]["epochs"] == 6
    assert config["training"]["calibration"]["epochs"] == 2 and config["training"]["threads"] == 1
    assert (run_dir / "history.csv").is_file()


def test_training_config_from_options():
    from towerkit.train import TrainConfig

    config = train_cli.training_config(TrainConfig(), 40, 7, 256, None, None, 2, False, 2)
    assert (config.calibration.epochs, config.estimator.epochs, config.finetune.epochs) == (10, 40, 0)
    tuned = train_cli.training_config(TrainConfig(), 40, 7, 256, None, 0, 2, True, 2)
    assert tuned.finetune.epochs == 5 and tuned.samples_per_epoch is None
    default = train_cli.training_config(TrainConfig(), None, 0, 512, None, None, 3, True, 2)
    assert default.estimator == TrainConfig().estimator and default.finetune.epochs == 10
    assert config.seed == 7 and config.batch_size == 256 and config.val_scenarios == 2


def test_user_errors_exit_2_with_one_line(tmp_path: Path):
    entry = Path(sys.executable).with_name("towerkit")  # the console script of the shared venv
    result = subprocess.run([str(entry), "train", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "r")],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "not a directory" in lines[0]


def test_camera_add_and_remove_commands(run_dir: Path, data_dir: Path, tmp_path: Path):
    group = typer.Typer()
    group.command("add")(train_cli.camera_add)
    group.command("remove")(train_cli.camera_remove)
    camera = camera_with(NEW_ID, lat_deg=1.357, lon_deg=103.9865, height_m=60.0, azimuth_deg=208.0)
    camera_yaml = tmp_path / f"{NEW_ID}.yaml"
    camera_yaml.write_text(yaml.safe_dump(camera.model_dump(mode="json")))
    added = tmp_path / "added"
    result = runner.invoke(group, ["add", str(camera_yaml), "--model", str(run_dir), "--data", str(data_dir),
                                   "--out", str(added), "--epochs", "1", "--threads", "1"])
    assert result.exit_code == 0, result.output
    assert f"{NEW_ID} alone" in result.output
    assert [c["id"] for c in json.loads((added / "config.json").read_text())["cameras"]][0] == NEW_ID
    removed = tmp_path / "removed"
    result = runner.invoke(group, ["remove", "wsss-cam1", "--model", str(added), "--out", str(removed)])
    assert result.exit_code == 0, result.output
    assert "wsss-cam2" in result.output and "wsss-cam1'" not in result.output
    result = runner.invoke(group, ["add", str(camera_yaml), "--model", str(run_dir), "--out", str(tmp_path / "x")])
    assert result.exit_code != 0 and "exactly one of --data" in str(result.exception)
