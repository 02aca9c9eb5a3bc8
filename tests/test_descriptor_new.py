"""`airport new` and `camera new`: validated like loaded descriptors, written atomically, refusals on one line."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from towerkit.descriptors import descriptor_sha256, load_airport, load_camera
from towerkit.descriptors.discovery import ENV_VAR

from .conftest import REPO

class Result:
    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture()
def run(monkeypatch, capsys):
    """The console entry point in-process (its error boundary included: one line, exit 2), in directory `cwd`."""
    from towerkit.cli.main import main

    def invoke(cwd: Path, *args: str) -> Result:
        monkeypatch.chdir(cwd)
        monkeypatch.delenv(ENV_VAR, raising=False)
        monkeypatch.setattr(sys, "argv", ["towerkit", *args])
        capsys.readouterr()
        try:
            main()
            code = 0
        except SystemExit as exit_:
            code = int(exit_.code or 0)
        out = capsys.readouterr()
        return Result(code, out.out, out.err)

    return invoke


def test_camera_new_puts_the_aim_point_on_the_principal_point(run, descriptor_tree: Path, registry):
    """From wsss-cam1's position and intrinsics, aimed at 5 NM: the nominal approach at 5 NM projects (through the
    camera model and cv2.projectPoints) onto the principal point, and a B737 there is as wide as from wsss-cam1."""
    import json

    cam1 = registry.camera("wsss-cam1")
    p = cam1.position
    result = run(descriptor_tree, "camera", "new", "wsss-cam7", "--airport", "WSSS", "--runway", "02L",
                 "--at", f"{p.lat_deg},{p.lon_deg},{p.height_m}", "--fx", f"{cam1.intrinsics.fx_px}",
                 "--size", f"{cam1.intrinsics.width_px}x{cam1.intrinsics.height_px}", "--aim-nm", "5")
    assert result.returncode == 0, result.stderr
    assert "aimed at 5 NM" in result.stdout and "wrote" in result.stdout
    assert run(descriptor_tree, "camera", "validate", "cameras/WSSS/wsss-cam7.yaml").returncode == 0
    ours = {r["dtt_nm"]: r for r in json.loads(run(descriptor_tree, "camera", "coverage", "wsss-cam7", "--json").stdout)["rows"]}
    theirs = {r["dtt_nm"]: r for r in json.loads(run(descriptor_tree, "camera", "coverage", "wsss-cam1", "--json").stdout)["rows"]}
    k = load_camera(descriptor_tree / "cameras/WSSS/wsss-cam7.yaml").intrinsics
    assert ours[5.0]["x_px"] == pytest.approx(k.cx_px, abs=0.05) and ours[5.0]["y_px"] == pytest.approx(k.cy_px, abs=0.05)
    assert ours[5.0]["width_px"] == pytest.approx(theirs[5.0]["width_px"], rel=0.02)


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (("--hfov", "120", "--aim-nm", "10"), "below the detector floor of 3 px"),
        (("--hfov", "20", "--fx", "3000"), "give exactly one of --hfov DEG or --fx PX"),
        (("--hfov", "20", "--at", "1.35,103.99"), "--at: expected LAT,LON,HEIGHT_M"),
        (("--hfov", "20", "--runway", "09"), "has no runway '09'"),
        (("--hfov", "20", "--size", "1920by1080"), "--size: expected WIDTHxHEIGHT"),
    ],
)
def test_camera_new_refuses_with_one_line_and_writes_nothing(run, descriptor_tree: Path, args, expected):
    base = {"--runway": "02L", "--at": "1.3553,103.9869,60"}
    extra = dict(zip(args[::2], args[1::2]))
    options = [x for k, v in {**base, **{k: v for k, v in extra.items() if k in base}}.items() for x in (k, v)]
    options += [x for k, v in extra.items() if k not in base for x in (k, v)]
    result = run(descriptor_tree, "camera", "new", "wsss-cam8", "--airport", "WSSS", *options)
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], result.stderr
    assert not (descriptor_tree / "cameras/WSSS/wsss-cam8.yaml").exists()


def test_camera_new_refuses_an_id_in_use_and_an_existing_file(run, descriptor_tree: Path):
    args = ("--airport", "WSSS", "--runway", "02L", "--at", "1.3553,103.9869,60", "--hfov", "20")
    taken = run(descriptor_tree, "camera", "new", "wsss-cam1", *args, "--out", "cameras/WSSS/other.yaml")
    assert taken.returncode == 2 and "already used by" in taken.stderr
    before = (descriptor_tree / "cameras/WSSS/wsss-cam1.yaml").read_bytes()
    exists = run(descriptor_tree, "camera", "new", "wsss-cam1", *args)
    assert exists.returncode == 2 and "already exists (give --force" in exists.stderr
    assert (descriptor_tree / "cameras/WSSS/wsss-cam1.yaml").read_bytes() == before


def test_airport_new_round_trips_and_refuses_bad_input(run, tmp_path: Path):
    args = ["airport", "new", "EGLL", "--name", "Heathrow", "--runway", "27R", "--threshold", "51.477667,-0.433333,23.77",
            "--course", "269.72", "--length-m", "3902", "--width-m", "50", "--geoid-undulation-m", "45.7",
            "--fap-nm", "9", "--fap-ft", "3000"]
    result = run(tmp_path, *args)
    assert result.returncode == 0, result.stderr
    ours = load_airport(tmp_path / "airports/EGLL.yaml")
    theirs = load_airport(REPO / "airports/EGLL.yaml")
    assert ours.runway("27R") == theirs.runway("27R")
    assert run(tmp_path, "airport", "validate", "airports/EGLL.yaml").returncode == 0
    digest = descriptor_sha256(ours)
    bad = run(tmp_path, *[a if a != "269.72" else "400" for a in args], "--force")
    assert bad.returncode == 2 and "runways.0.course_deg" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
    assert descriptor_sha256(load_airport(tmp_path / "airports/EGLL.yaml")) == digest  # the old file is intact
    shown = run(tmp_path, "airport", "show", "EGLL", "--json")
    assert shown.returncode == 0 and '"lat_deg": 51.477667' in shown.stdout
