"""Descriptor validation: the embedded data loads; bad files give one file:line:col line per problem."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from towerkit.descriptors import Registry, descriptor_sha256, load_airport, load_camera
from towerkit.errors import DescriptorError

from .conftest import REPO


def test_embedded_descriptors_load(registry):
    assert set(registry.airports) >= {"WSSS", "EGLL"}
    wsss = registry.airport("WSSS")
    assert [r.designator for r in wsss.runways] == ["02L", "20R", "02C", "20C"]
    assert wsss.runway("02L").ils.glide_slope_deg == 3.0
    assert [c.id for c in registry.cameras_at("WSSS", "02L")][:2] == ["wsss-cam1", "wsss-cam2"]
    assert len(registry.cameras_at("EGLL")) == 2


def test_hfov_resolves_to_focal_length_and_centre(registry):
    camera = registry.camera("egll-cam1")
    k = camera.intrinsics
    assert k.fx_px == pytest.approx(960.0 / math.tan(math.radians(10.0)))
    assert (k.cx_px, k.cy_px) == (959.5, 539.5)
    assert k.hfov_deg == pytest.approx(20.0)


def test_descriptors_are_frozen(registry):
    with pytest.raises(Exception):
        registry.camera("wsss-cam1").fps = 10  # type: ignore[misc]


def test_descriptor_hash_changes_with_content(registry):
    camera = registry.camera("wsss-cam1")
    moved = camera.model_copy(update={"fps": 25.0})
    assert descriptor_sha256(camera) == descriptor_sha256(registry.camera("wsss-cam1"))
    assert descriptor_sha256(camera) != descriptor_sha256(moved)


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


CAMERA = """\
id: test-cam
airport: WSSS
runway: 02L
position: {lat_deg: 1.355, lon_deg: 103.984, height_m: 24.9}
orientation: {azimuth_deg: 207.3, elevation_deg: 2.5}
intrinsics:
  width_px: 1920
  height_px: 1080
  fx_px: 5000.0
  fy_px: 5000.0
fps: 30
"""


def _single_problem(call) -> str:
    with pytest.raises(DescriptorError) as info:
        call()
    assert len(info.value.problems) == 1, info.value.problems
    return info.value.problems[0]


def test_wrong_type_points_at_line_and_column(tmp_path):
    path = _write(tmp_path / "cam.yaml", CAMERA.replace("width_px: 1920", "width_px: wide"))
    line = _single_problem(lambda: load_camera(path))
    assert line.startswith(f"{path}:7:13: intrinsics.width_px: ")
    assert "(got 'wide')" in line


def test_out_of_range_latitude(tmp_path):
    path = _write(tmp_path / "cam.yaml", CAMERA.replace("lat_deg: 1.355", "lat_deg: 91.5"))
    line = _single_problem(lambda: load_camera(path))
    assert line.startswith(f"{path}:4:21: position.lat_deg: ")
    assert "less than or equal to 90" in line and "(got 91.5)" in line


def test_misspelled_key_points_at_the_key(tmp_path):
    path = _write(tmp_path / "cam.yaml", CAMERA.replace("fps: 30", "fsp: 30"))
    line = _single_problem(lambda: load_camera(path))
    assert line == f"{path}:11:1: fsp: unknown key (misspelled?) (got 30)"


def test_unknown_runway_is_a_cross_file_error(descriptor_tree):
    path = _write(descriptor_tree / "cameras" / "WSSS" / "bad.yaml", CAMERA.replace("runway: 02L", "runway: 03R"))
    with pytest.raises(DescriptorError) as info:
        Registry.from_root(descriptor_tree)
    (line,) = info.value.problems
    assert line.startswith(f"{path}:3:9: runway: airport WSSS has no such runway")
    assert "available: 02L, 20R, 02C, 20C" in line and "(got '03R')" in line


def test_unknown_airport(descriptor_tree):
    _write(descriptor_tree / "cameras" / "WSSS" / "bad.yaml", CAMERA.replace("airport: WSSS", "airport: ZZZZ"))
    with pytest.raises(DescriptorError, match=r"bad.yaml:2:10: airport: unknown airport \(known: EGLL, WSSS\)"):
        Registry.from_root(descriptor_tree)


def test_several_problems_one_line_each(tmp_path):
    text = CAMERA.replace("lat_deg: 1.355", "lat_deg: -95").replace("fps: 30", "fps: 0\ncolour: red")
    path = _write(tmp_path / "cam.yaml", text)
    with pytest.raises(DescriptorError) as info:
        load_camera(path)
    assert len(info.value.problems) == 3
    assert all(p.startswith(f"{path}:") for p in info.value.problems)


def test_principal_point_must_be_inside(tmp_path):
    path = _write(tmp_path / "cam.yaml", CAMERA.replace("fy_px: 5000.0", "fy_px: 5000.0\n  cx_px: 2500"))
    assert "principal point" in _single_problem(lambda: load_camera(path))


def test_hfov_and_focal_length_are_exclusive(tmp_path):
    path = _write(tmp_path / "cam.yaml", CAMERA.replace("fy_px: 5000.0", "fy_px: 5000.0\n  hfov_deg: 20"))
    assert "either hfov_deg or fx_px" in _single_problem(lambda: load_camera(path))


def test_yaml_syntax_error_has_position(tmp_path):
    path = _write(tmp_path / "cam.yaml", "id: [unclosed\n")
    line = _single_problem(lambda: load_camera(path))
    assert line.startswith(f"{path}:") and "invalid YAML" in line


AIRPORT = (REPO / "airports" / "WSSS.yaml").read_text()


def test_runway_designator_format(tmp_path):
    path = _write(tmp_path / "WSSS.yaml", AIRPORT.replace("designator: 02C", "designator: 2C"))
    assert "runway designator must be 01-36" in _single_problem(lambda: load_airport(path))


def test_fixes_must_be_ordered(tmp_path):
    text = AIRPORT.replace("{name: D4.0, distance_nm: 4.0", "{name: D9.0, distance_nm: 9.0")
    path = _write(tmp_path / "WSSS.yaml", text)
    assert "ordered by increasing distance_nm" in _single_problem(lambda: load_airport(path))


def test_reciprocal_ends_must_agree(tmp_path):
    path = _write(tmp_path / "WSSS.yaml", AIRPORT.replace("course_deg: 203.02\n    length_m: 4000\n    width_m: 60\n    displaced", "course_deg: 190.0\n    length_m: 4000\n    width_m: 60\n    displaced"))
    assert "not reciprocal" in _single_problem(lambda: load_airport(path))
    moved = AIRPORT.replace("lat_deg: 1.3760985", "lat_deg: 1.3860985")
    path = _write(tmp_path / "WSSS.yaml", moved)
    assert "apart" in _single_problem(lambda: load_airport(path)) or "azimuth" in _single_problem(lambda: load_airport(path))
