"""`pip install towerkit` (no extras) is a tower: a fresh venv without torch verifies and runs a real bundle, and the
train-side commands stop with one line naming the extra.

The venv is made once per test session (a real install of this checkout and its declared dependencies from the
configured wheel index, about 20 s); the bundle is built here, in the test venv, which has torch.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmarks.untrained_bundle import approach_boxes, make_run
from .conftest import REPO

N_FRAMES = 10
#: What a copy of the checkout leaves out: environments, caches and build leftovers.
IGNORED = shutil.ignore_patterns(".venv", ".git", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache",
                                 ".hypothesis", "data", "runs", "out")


def _env() -> dict[str, str]:
    """The environment of a clean shell: nothing of this venv or checkout leaks in."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME", "TOWERKIT_ROOT")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


@pytest.fixture(scope="session")
def tower_venv(tmp_path_factory) -> Path:
    """A fresh venv (no pip, no site packages) holding `pip install <checkout>` with no extras; returns its bin/.

    The checkout is copied (a build writes into its source tree) and built into a wheel with this venv's pip and
    setuptools, then this pip installs the wheel and its declared dependencies into the new venv: what
    `pip install .` does, without setting up a second pip and an isolated build environment (half a minute)."""
    root = tmp_path_factory.mktemp("tower-install")
    source = root / "towerkit-src"
    shutil.copytree(REPO, source, ignore=IGNORED)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    built = subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(root / "dist"), str(source)],
                           capture_output=True, text=True, env=_env(), cwd=root, timeout=300)
    assert built.returncode == 0, built.stderr[-3000:]
    (wheel,) = (root / "dist").glob("towerkit-*.whl")
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, env=_env(), timeout=120)
    installed = subprocess.run([*pip, "--python", str(venv / "bin" / "python"), "install", "--no-compile", str(wheel)],
                               capture_output=True, text=True, env=_env(), cwd=root, timeout=600)
    assert installed.returncode == 0, installed.stderr[-3000:]
    return venv / "bin"


@pytest.fixture(scope="module")
def bundle(tmp_path_factory, registry) -> Path:
    pytest.importorskip("torch")
    from towerkit.export import build_bundle

    root = tmp_path_factory.mktemp("tower-bundle")
    return build_bundle(make_run(root / "run", registry), root / "WSSS-02L.tkb").path


def _detections_csv(path: Path, registry) -> Path:
    """The nominal approach's true boxes of both cameras as a detections CSV (docs/RUNTIME.md)."""
    parts = []
    for camera_id in ("wsss-cam1", "wsss-cam2"):
        boxes = approach_boxes(registry, camera_id, N_FRAMES)
        parts.append(pd.DataFrame({
            "frame": np.arange(N_FRAMES), "t_s": np.arange(N_FRAMES) / 30.0, "camera_id": camera_id,
            "x_px": boxes[:, 0], "y_px": boxes[:, 1], "w_px": boxes[:, 2], "h_px": boxes[:, 3], "score": 0.9,
        }))
    pd.concat(parts).sort_values(["frame", "camera_id"]).to_csv(path, index=False)
    return path


def _run(bin_dir: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(bin_dir / "towerkit"), *args], capture_output=True, text=True, env=_env(), cwd=cwd,
                          timeout=180)


def test_tower_install_has_no_torch(tower_venv, tmp_path):
    probe = ("import importlib.util as u, json; "
             "print(json.dumps({m: u.find_spec(m) is not None for m in "
             "('torch', 'safetensors', 'matplotlib', 'openap', 'scipy', 'onnxruntime', 'cv2', 'towerkit')}))")
    found = json.loads(subprocess.run([str(tower_venv / "python"), "-c", probe], capture_output=True, text=True,
                                      env=_env(), cwd=tmp_path, check=True).stdout)
    assert found == {"torch": False, "safetensors": False, "matplotlib": False, "openap": False, "scipy": False,
                     "onnxruntime": True, "cv2": True, "towerkit": True}
    where = subprocess.run([str(tower_venv / "python"), "-c", "import towerkit; print(towerkit.__file__)"],
                           capture_output=True, text=True, env=_env(), cwd=tmp_path, check=True).stdout
    assert str(tower_venv.parent) in where  # the installed copy, not this checkout


def test_tower_install_verifies_and_runs_a_bundle(tower_venv, bundle, registry, tmp_path):
    verified = _run(tower_venv, "bundle", "verify", str(bundle), cwd=tmp_path)
    assert verified.returncode == 0, verified.stderr[-2000:]
    assert "smoke inference" in verified.stdout and "FAILED" not in verified.stdout
    boxes = _detections_csv(tmp_path / "boxes.csv", registry)
    ran = _run(tower_venv, "run", "--bundle", str(bundle), "--detections", str(boxes), "--out", "tracks.csv",
               cwd=tmp_path)
    assert ran.returncode == 0, ran.stderr[-2000:]
    table = pd.read_csv(tmp_path / "tracks.csv")
    assert list(table["frame"]) == list(range(N_FRAMES))
    assert (table["cameras"] == "wsss-cam1;wsss-cam2").all()
    assert table["lat_deg"].between(1.2, 1.4).all() and table["lon_deg"].between(103.8, 104.1).all()


@pytest.mark.parametrize("args", [
    ("train", "--data", "data", "--out", "runs/x"),
    ("bundle", "build", "--model", "runs/x", "--out", "b.tkb"),
    ("render", "preview", "--out", "preview.png"),
])
def test_train_side_commands_name_the_extra(tower_venv, tmp_path, args):
    result = _run(tower_venv, *args, cwd=tmp_path)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, result.stderr[-2000:]
    assert f"`towerkit {' '.join(a for a in args[:2] if not a.startswith('-'))}`" in lines[0]
    assert "pip install 'towerkit[train]'" in lines[0] and "torch" in lines[0]
    assert not any(tmp_path.iterdir())  # stopped before writing anything
