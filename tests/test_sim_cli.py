"""`towerkit simulate`: a small dataset end to end through the installed entry point, and one-line errors (exit 2)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from towerkit.data import load_dataset

from .conftest import REPO

TOWERKIT = Path(sys.executable).with_name("towerkit")


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(TOWERKIT), "simulate", *args], capture_output=True, text=True, cwd=REPO, timeout=120)


def test_simulate_writes_a_dataset_and_one_summary_line(tmp_path):
    out = tmp_path / "wsss"
    result = run("--airport", "WSSS", "--runway", "02L", "--scenarios", "5", "--seed", "1", "--max-seconds", "0.5", "--out", str(out), "--cameras", "wsss-cam1,wsss-cam2")
    assert result.returncode == 0, result.stderr
    summary = [line for line in result.stdout.splitlines() if line.startswith("wrote")]
    assert len(summary) == 1
    assert "5 scenarios, 75 truth rows, 150 box rows" in summary[0] and "wsss-cam1" in summary[0] and str(out) in summary[0]
    dataset = load_dataset(out)
    assert dataset.manifest["seed"] == 1 and dataset.camera_ids == ("wsss-cam1", "wsss-cam2")
    detected = int(dataset.boxes.loc[dataset.boxes["camera_id"] == "wsss-cam1", "detected"].sum())
    assert f"wsss-cam1 {detected}/75" in summary[0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--aircraft", "C172"), "unknown aircraft type 'C172'"),
        (("--runway", "20R"), "no camera watches WSSS 20R"),
        (("--airport", "KJFK"), "no airport 'KJFK'"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys, args, message):
    """In-process through the console entry point (`towerkit.cli.main.main`), which maps errors to exit codes."""
    from towerkit.cli.main import main

    monkeypatch.setattr(sys, "argv", ["towerkit", "simulate", *args, "--out", str(tmp_path / "d")])
    with pytest.raises(SystemExit) as exit_:
        main()
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], lines
    assert not (tmp_path / "d").exists()
