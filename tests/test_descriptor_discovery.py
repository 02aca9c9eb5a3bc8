"""Descriptor discovery (--root, $TOWERKIT_ROOT, the working directory's project, the shipped airports), the wheel's
package data, and the descriptors a run directory carries."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from towerkit.descriptors import Registry
from towerkit.descriptors.discovery import ENV_VAR, embedded_root, find_root

from .conftest import REPO


def test_discovery_order(tmp_path: Path, descriptor_tree: Path):
    nested = descriptor_tree / "site" / "deep"
    nested.mkdir(parents=True)
    other = tmp_path / "other"
    (other / "airports").mkdir(parents=True)
    env = {ENV_VAR: str(other)}
    assert find_root(other / "x", cwd=nested, environ=env) == find_root(other / "x", cwd=nested, environ={})
    assert find_root(other / "x", cwd=nested, environ=env).source == "--root"
    assert find_root(None, cwd=nested, environ=env).path == other
    found = find_root(None, cwd=nested, environ={})
    assert (found.path, found.source) == (descriptor_tree.resolve(), "working directory")
    outside = tmp_path.parent / f"{tmp_path.name}-empty"
    outside.mkdir()
    shipped = find_root(None, cwd=outside, environ={})
    assert shipped.source == "embedded" and not shipped.writable and (shipped.path / "airports" / "WSSS.yaml").is_file()


def test_cli_finds_the_working_directory_project(tmp_path: Path):
    """A user's own camera in ./cameras is found without --root (the issue: it was "no camera" until --root .)."""
    shutil.copytree(REPO / "airports", tmp_path / "airports")
    shutil.copytree(REPO / "cameras" / "WSSS", tmp_path / "cameras" / "WSSS")
    text = (tmp_path / "cameras/WSSS/wsss-cam3.yaml").read_text().replace("id: wsss-cam3", "id: wsss-cam4")
    (tmp_path / "cameras/WSSS/wsss-cam4.yaml").write_text(text)
    (tmp_path / "sub").mkdir()
    env = {k: v for k, v in os.environ.items() if k != ENV_VAR}
    towerkit = Path(sys.executable).with_name("towerkit")
    result = subprocess.run([str(towerkit), "camera", "list", "--json"], cwd=tmp_path / "sub", env=env,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "wsss-cam4" in result.stdout and str(tmp_path / "cameras/WSSS/wsss-cam4.yaml") in result.stdout
    missing = subprocess.run([str(towerkit), "camera", "coverage", "nope"], cwd=tmp_path, env=env,
                             capture_output=True, text=True)
    assert missing.returncode == 2 and "(working directory): no camera 'nope'" in missing.stderr


def test_wheel_ships_the_airports_and_cameras(tmp_path: Path):
    """Build a real wheel from a copy of the sources; unpacked without the checkout, it finds WSSS and EGLL."""
    source = tmp_path / "src"
    source.mkdir()
    for name in ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md"):
        shutil.copy(REPO / name, source / name)
    for tree in ("towerkit", "airports", "cameras"):
        shutil.copytree(REPO / tree, source / tree, ignore=shutil.ignore_patterns("__pycache__", "_embedded"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(tmp_path / "dist"), str(source)], check=True, capture_output=True)
    (wheel,) = (tmp_path / "dist").glob("towerkit-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    expected = {f"towerkit/_embedded/{p.relative_to(REPO).as_posix()}"
                for p in [*REPO.glob("airports/*.yaml"), *REPO.glob("cameras/*/*.yaml")]}
    assert expected <= set(names), sorted(expected - set(names))
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = ("from towerkit.descriptors import Registry; r = Registry.discover(); "
            "print(r.source, r.root, ','.join(sorted(r.airports)), len(r.cameras), sep='|')")
    empty = tmp_path / "empty"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k != ENV_VAR}
    env["PYTHONPATH"] = str(site)
    out = subprocess.run([sys.executable, "-c", code], cwd=empty, env=env, capture_output=True, text=True, check=True)
    source_name, root, airports, cameras = out.stdout.strip().split("|")
    assert source_name == "embedded" and Path(root) == site / "towerkit" / "_embedded"
    assert airports == "EGLL,WSSS" and int(cameras) == 5


def test_registry_with_run_fills_only_what_the_tree_lacks(tmp_path: Path, registry: Registry):
    from towerkit.descriptors.writing import tree_files

    run = tmp_path / "run"
    cam3 = registry.camera("wsss-cam3")
    moved = cam3.model_copy(update={"id": "wsss-cam9"})
    for relative, text in tree_files([registry.airport("WSSS")], [moved, registry.camera("wsss-cam1")]).items():
        (run / "descriptors" / relative).parent.mkdir(parents=True, exist_ok=True)
        (run / "descriptors" / relative).write_text(text)
    merged = registry.with_run(run)
    assert merged.camera("wsss-cam9") == moved
    assert merged.path_of("wsss-cam1") == registry.path_of("wsss-cam1")  # the tree's own file wins
    assert registry.with_run(tmp_path / "no-run") is registry
    assert embedded_root().is_dir()


def test_a_tree_camera_may_name_an_airport_only_the_run_carries(tmp_path):
    """A new camera file in the user's tree, its airport only in the run directory: bundle build / camera add
    must find both (the plain tree alone still refuses the camera, naming the airport)."""
    import shutil

    import pytest

    from towerkit.descriptors import Registry
    from towerkit.descriptors.registry import RUN_DESCRIPTORS_DIR
    from towerkit.errors import DescriptorError

    repo = Path(__file__).resolve().parents[1]
    tree = tmp_path / "project"
    (tree / "airports").mkdir(parents=True)
    (tree / "cameras" / "WSSS").mkdir(parents=True)
    shutil.copy(repo / "cameras" / "WSSS" / "wsss-cam3.yaml", tree / "cameras" / "WSSS" / "wsss-cam3.yaml")
    run = tmp_path / "run"
    (run / RUN_DESCRIPTORS_DIR / "airports").mkdir(parents=True)
    shutil.copy(repo / "airports" / "WSSS.yaml", run / RUN_DESCRIPTORS_DIR / "airports" / "WSSS.yaml")

    with pytest.raises(DescriptorError, match="unknown airport"):
        Registry.discover(tree)
    registry = Registry.discover_for_run(tree, run)
    assert registry.camera("wsss-cam3").airport == "WSSS"
    assert registry.airport("WSSS").icao == "WSSS"
    assert registry.paths["camera:wsss-cam3"].is_relative_to(tree)
