"""The entry-point registry: cheap listing, lazy loading, the per-plugin error table, duplicates, the motion plugin.

Broken and duplicate plugins are real distributions: a `*.dist-info` folder with METADATA and entry_points.txt
in a temporary directory put on sys.path, which importlib.metadata finds like any installed package.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from towerkit.detect import Detections, DetectorRegistry
from towerkit.detect.settings import parse_settings
from towerkit.errors import DetectorError

BUILT_INS = {"oracle", "contrast", "onnx-yolo"}


def make_dist(root: Path, name: str, entry_points: dict[str, str], modules: dict[str, str] | None = None) -> None:
    """A minimal installed distribution `name` 0.1 under root, declaring towerkit.detectors entry points."""
    info = root / f"{name.replace('-', '_')}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    lines = "".join(f"{k} = {v}\n" for k, v in entry_points.items())
    (info / "entry_points.txt").write_text(f"[towerkit.detectors]\n{lines}")
    for module, source in (modules or {}).items():
        (root / f"{module}.py").write_text(source)


def test_built_ins_and_the_motion_plugin_are_listed_from_installed_metadata():
    entries = {e.name: e for e in DetectorRegistry().entries()}
    assert BUILT_INS <= set(entries)
    assert all(entries[n].distribution == "towerkit" and entries[n].status == "available" for n in BUILT_INS)
    assert entries["oracle"].target == "towerkit.detect.backends.oracle:create"
    import towerkit_motion

    motion = entries["motion"]
    assert (motion.distribution, motion.version, motion.target) == (
        "towerkit-motion", towerkit_motion.__version__, "towerkit_motion.detector:create")


def test_listing_imports_no_backend():
    import subprocess

    code = ("import sys; from towerkit.detect import list_detectors; names = [e.name for e in list_detectors()]; "
            "print(sorted(names), [m for m in ('cv2', 'onnxruntime', 'torch') if m in sys.modules], "
            "[m for m in sys.modules if m.startswith(('towerkit.detect.backends.', 'towerkit_motion'))])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().endswith("[] []"), out
    assert "'contrast'" in out and "'motion'" in out


def test_unknown_name_lists_the_alternatives():
    with pytest.raises(DetectorError) as info:
        DetectorRegistry().create("yolo-v99")
    message = str(info.value)
    assert "unknown detector 'yolo-v99'; available:" in message
    assert all(name in message for name in BUILT_INS | {"motion"})


def test_a_broken_plugin_fails_only_when_asked_for(tmp_path, monkeypatch):
    make_dist(tmp_path, "broken-plugin", {"broken": "towerkit_test_no_such_module:create",
                                          "crashing": "towerkit_test_crashing:create"},
              {"towerkit_test_crashing": "raise RuntimeError('plugin bug at import')\n"})
    monkeypatch.syspath_prepend(str(tmp_path))
    registry = DetectorRegistry()
    entries = {e.name: e for e in registry.entries()}
    assert entries["broken"].status == "available" and entries["broken"].distribution == "broken-plugin"
    with pytest.raises(DetectorError, match="ModuleNotFoundError: No module named 'towerkit_test_no_such_module'"):
        registry.create("broken")
    with pytest.raises(DetectorError, match="RuntimeError: plugin bug at import"):
        registry.factory("crashing")
    stored = {e.name: e for e in registry.entries()}
    assert stored["broken"].status == "error" and "broken-plugin 0.1" in stored["broken"].error
    with pytest.raises(DetectorError) as again:
        registry.create("broken")
    assert stored["broken"].error in str(again.value)
    # every other backend still works, and a fresh listing still shows everything
    assert isinstance(registry.create("contrast")(np.full((64, 64, 3), 200, np.uint8)), Detections)
    checked = {e.name: e.status for e in DetectorRegistry().check()}
    assert checked["broken"] == checked["crashing"] == "error" and checked["oracle"] == "loaded"


def test_duplicate_names_are_an_error_naming_both_distributions(tmp_path, monkeypatch):
    make_dist(tmp_path, "copycat-detectors", {"contrast": "copycat:create"})
    monkeypatch.syspath_prepend(str(tmp_path))
    registry = DetectorRegistry()
    entry = {e.name: e for e in registry.entries()}["contrast"]
    assert entry.status == "error" and "towerkit" in entry.error and "copycat-detectors" in entry.error
    owners = "duplicate detector name 'contrast': registered by copycat-detectors 0.1 .* and towerkit "
    with pytest.raises(DetectorError, match=owners):
        registry.create("contrast")
    assert registry.create("oracle", truth=[np.zeros((0, 4))]) is not None


def test_bad_settings_and_bad_factories_raise_detector_error(tmp_path, monkeypatch):
    make_dist(tmp_path, "odd-plugin", {"not-a-detector": "towerkit_test_odd:create"},
              {"towerkit_test_odd": "def create(**settings):\n    return 42\n"})
    monkeypatch.syspath_prepend(str(tmp_path))
    registry = DetectorRegistry()
    with pytest.raises(DetectorError, match="rejected settings.*kernel_size"):
        registry.create("contrast", kernel_size=15)
    with pytest.raises(DetectorError, match="returned int"):
        registry.create("not-a-detector")


def test_motion_plugin_finds_a_moving_aircraft():
    registry = DetectorRegistry()
    motion = registry.create("motion", warmup_frames=3)
    assert motion.info.name == "motion"
    rng = np.random.default_rng(0)
    found = []
    for i in range(12):
        frame = np.clip(200 + rng.normal(0, 1.5, (240, 320, 3)), 0, 255).astype(np.uint8)
        frame[100:106, 40 + 8 * i:52 + 8 * i] = 40
        found.append(motion(frame))
    assert all(len(d) == 0 for d in found[:3])
    last = found[-1]
    assert len(last) >= 1
    x, y = last.xywh[np.argmax(last.score), :2]
    assert abs(y - 102.5) <= 2 and 40 + 8 * 11 - 4 <= x <= 52 + 8 * 11 + 4


def test_parse_settings_reads_yaml_values():
    assert parse_settings(["k_sigma=6.5", "classes=[4, 5]", "rgb=false", "model=/m/y.onnx", "camera_id=wsss-cam1",
                           "num_classes=null", "noise=none", "horizon=auto"]) == {
        "k_sigma": 6.5, "classes": [4, 5], "rgb": False, "model": "/m/y.onnx", "camera_id": "wsss-cam1",
        "num_classes": None, "noise": "none", "horizon": "auto"}
    with pytest.raises(DetectorError, match="key=value"):
        parse_settings(["k_sigma"])
    with pytest.raises(DetectorError, match="given twice"):
        parse_settings(["a=1", "a=2"])


def test_a_stale_copy_of_towerkit_metadata_first_on_sys_path_does_not_hide_the_built_ins(tmp_path, monkeypatch):
    # what a leftover `towerkit.egg-info` in the working directory looks like to importlib.metadata
    info = tmp_path / "towerkit-0.0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: towerkit\nVersion: 0.0.1\n")
    (info / "entry_points.txt").write_text("[console_scripts]\ntowerkit = towerkit.cli.main:main\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    from importlib import metadata

    assert not [ep for ep in metadata.entry_points(group="towerkit.detectors") if ep.dist.name == "towerkit"]
    entries = {e.name: e for e in DetectorRegistry().entries()}
    import towerkit

    assert BUILT_INS <= set(entries) and entries["oracle"].version == towerkit.__version__
