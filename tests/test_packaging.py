"""Packaging: a cheap `import towerkit`, the CLI entry point, the one-line errors with exit code 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import REPO

TOWERKIT = Path(sys.executable).with_name("towerkit")


def test_import_towerkit_loads_no_heavy_library():
    code = "import sys, towerkit, towerkit.errors; heavy = [m for m in ('torch', 'onnxruntime', 'cv2') if m in sys.modules]; print(heavy)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"


def _commands(group, prefix: str = ""):
    """(name, callback) of every command of a typer app, sub-groups included."""
    for info in group.registered_commands:
        yield f"{prefix}{info.name or info.callback.__name__}", info.callback
    for info in group.registered_groups:
        yield from _commands(info.typer_instance, f"{prefix}{info.name} ")


def test_every_command_outside_the_tower_cli_checks_the_training_extra():
    """A command defined outside the tower's CLI modules (tests/test_layering.py TOWER_CLI) may import torch when it
    runs, so it must be registered through towerkit.cli.extras.train_side (one line naming the extra on a tower);
    the tower's own commands must not be."""
    from towerkit.cli.main import app

    from .test_layering import TOWER_CLI

    commands = dict(_commands(app))
    wrong = [name for name, callback in commands.items()
             if getattr(callback, "needs_train_extra", False) == (getattr(callback, "__wrapped__", callback).__module__ in TOWER_CLI)]
    assert not wrong, wrong
    assert {"train", "bundle build", "camera add", "render clip", "benchmark paper"} <= {
        name for name, callback in commands.items() if getattr(callback, "needs_train_extra", False)}
    assert {"run", "bundle verify", "detect", "camera validate"} <= set(commands)


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(TOWERKIT), *args], capture_output=True, text=True, cwd=REPO)


def test_version_and_help():
    assert run("--version").stdout.strip().startswith("towerkit ")
    assert run("--help").returncode == 0
    assert run("camera", "--help").returncode == 0


def test_coverage_of_camera_one(registry):
    from towerkit.camera import CameraModel
    from towerkit.camera.coverage import approach_coverage
    from towerkit.geo import RunwayFrame
    import numpy as np

    wsss = registry.airport("WSSS")
    for camera_id in ("wsss-cam1", "wsss-cam2"):
        camera = CameraModel.from_descriptor(registry.camera(camera_id), wsss)
        rows = approach_coverage(camera, RunwayFrame.of(wsss, "02L"), np.arange(2.0, 10.5, 0.5), 34.32)
        assert all(row.in_view for row in rows), camera_id
    camera = CameraModel.from_descriptor(registry.camera("wsss-cam1"), wsss)
    (ten,) = approach_coverage(camera, RunwayFrame.of(wsss, "02L"), np.array([10.0]), 34.32)
    assert 8.0 <= ten.width_px <= 10.0
    result = run("camera", "coverage", "wsss-cam1")
    assert result.returncode == 0 and "10" in result.stdout


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("width_px: 1920", "width_px: wide", ":8:"),
        ("lat_deg: 1.355", "lat_deg: 91.5", "position.lat_deg"),
        ("fps: 30", "fsp: 30", "fsp: unknown key"),
        ("runway: 02L", "runway: 03R", "runway: airport WSSS has no such runway"),
    ],
)
def test_bad_camera_gives_one_line_and_exit_2(tmp_path, old, new, expected):
    text = (REPO / "cameras" / "WSSS" / "wsss-cam1.yaml").read_text()
    assert old in text
    path = tmp_path / "cam.yaml"
    path.write_text(text.replace(old, new))
    result = run("camera", "validate", str(path))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and expected in lines[0], result.stderr
    assert "Traceback" not in result.stderr


def test_good_descriptors_validate():
    assert run("airport", "validate", *map(str, sorted((REPO / "airports").glob("*.yaml")))).returncode == 0
    assert run("camera", "validate", *map(str, sorted((REPO / "cameras").glob("*/*.yaml")))).returncode == 0
