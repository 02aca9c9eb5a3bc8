"""An onnx-yolo bundle carries its YOLO weights (issue 14: detector.json stored the build machine's absolute
`model=` path; after moving the file `verify` said "detector backend ok" and `run` failed).

Real components throughout: a YOLOv8-layout ONNX graph with named classes, the `bundle build` / `verify` / `run`
CLI in-process, a real OpenCV video, zip and directory bundles."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from benchmarks.untrained_bundle import make_run
from tests.test_detect_yolo_plugin import candidates, v8_model

pytest.importorskip("torch")

from towerkit.bundle import open_bundle, verify_bundle  # noqa: E402
from towerkit.bundle.manifest import sha256_bytes  # noqa: E402
from towerkit.cli.main import app  # noqa: E402
from towerkit.errors import BundleError  # noqa: E402

runner = CliRunner()
# one airplane at the centre of the 640 x 640 input: in a 1920 x 1080 frame (scale 1/3, 140 rows of padding at the
# top) its box is centred at (959.5, 539.5), 90 x 36 px
BOX_PX = (959.5, 539.5, 90.0, 36.0)


def cli(*args: str) -> str:
    result = runner.invoke(app, list(args), catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


@pytest.fixture(scope="module")
def yolo_bundle(tmp_path_factory, registry) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("assets")
    run = make_run(root / "run", registry)
    (root / "weights").mkdir()
    (root / "weights2").mkdir()
    model = v8_model(root / "weights" / "my-aircraft.onnx", {0: "airplane", 1: "bird"},
                     candidates(2, [(320.0, 320.0, 30.0, 12.0, 0, 0.9)]))
    other = v8_model(root / "weights2" / "my-aircraft.onnx", {0: "airplane"},  # same name, other weights
                     candidates(1, [(320.0, 320.0, 30.0, 12.0, 0, 0.8)]))
    bundles = {}
    for name in ("dir.tkb", "zip.zip"):
        cli("bundle", "build", "--model", str(run), "--out", str(root / name), "--detector", "onnx-yolo",
            "--setting", f"model={model}", "--camera-setting", f"wsss-cam2:model={other}", "--mode", "direct")
        bundles[name] = root / name
    shutil.rmtree(root / "weights2")
    shutil.rmtree(root / "weights")  # the build machine's files are gone: the bundles must not need them
    frames = np.full((3, 1080, 1920, 3), 90, np.uint8)
    video = root / "cam1.mp4"
    import cv2

    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (1920, 1080))
    for frame in frames:
        writer.write(frame)
    writer.release()
    return {**bundles, "video": video, "root": root}


def test_file_settings_are_copied_in_with_sha256_and_a_bundle_path(yolo_bundle):
    directory = yolo_bundle["dir.tkb"]
    detector = json.loads((directory / "detector.json").read_text())
    assert detector["settings"]["model"] == "assets/my-aircraft.onnx"
    refs = {a["path"]: a for a in detector["assets"]}
    assert refs["assets/my-aircraft.onnx"]["sha256"] == sha256_bytes((directory / "assets/my-aircraft.onnx").read_bytes())
    other = detector["camera_settings"]["wsss-cam2"]["model"]  # same file name, other bytes: a prefixed path
    assert other == f"assets/{refs[other]['sha256'][:12]}-my-aircraft.onnx" and refs[other]["camera_id"] == "wsss-cam2"
    manifest = json.loads((directory / "manifest.json").read_text())
    assert {"assets/my-aircraft.onnx", other} <= {f["path"] for f in manifest["files"]}
    for name in ("dir.tkb", "zip.zip"):  # load points the settings inside the (extracted) bundle
        spec = open_bundle(yolo_bundle[name]).detector
        model = Path(spec.settings["model"])
        assert model.is_file() and sha256_bytes(model.read_bytes()) == refs["assets/my-aircraft.onnx"]["sha256"]
        cam2 = Path(spec.settings_for("wsss-cam2")["model"])
        assert cam2.is_file() and sha256_bytes(cam2.read_bytes()) == refs[other]["sha256"]
    assert str(open_bundle(directory).detector.settings["model"]).startswith(str(directory.resolve()))


def test_verify_and_run_use_the_bundled_model_after_the_original_is_gone(yolo_bundle, tmp_path):
    for name in ("dir.tkb", "zip.zip"):
        report = verify_bundle(yolo_bundle[name])
        assert report.first_failure is None, report.first_failure
        assert "2 setting(s) use files inside the bundle" in str(report.checks)
        out = tmp_path / f"{name}.csv"
        cli("run", "--bundle", str(yolo_bundle[name]), "--video", f"wsss-cam1={yolo_bundle['video']}", "--out", str(out),
            "--no-track", "--start-time", "2026-12-16T16:30:00+08:00")
        rows = pd.read_csv(out)
        assert len(rows) == 3 and rows.lat_deg.notna().all() and (rows.cameras == "wsss-cam1").all()
        # a video file: time_utc = --start-time (here in Singapore time) + frame / fps (the camera's 30 fps)
        assert list(rows.time_utc) == ["2026-12-16T08:30:00.000Z", "2026-12-16T08:30:00.033Z", "2026-12-16T08:30:00.067Z"]
    # the same box replayed from a CSV gives the same positions: the detector saw BOX_PX
    boxes = tmp_path / "boxes.csv"
    pd.DataFrame([{"frame": k, "t_s": k / 25.0, "camera_id": "wsss-cam1", "x_px": BOX_PX[0], "y_px": BOX_PX[1],
                   "w_px": BOX_PX[2], "h_px": BOX_PX[3], "score": 0.9} for k in range(3)]).to_csv(boxes, index=False)
    cli("run", "--bundle", str(yolo_bundle["zip.zip"]), "--detections", str(boxes), "--out", str(tmp_path / "r.csv"),
        "--no-track")
    replay = pd.read_csv(tmp_path / "r.csv")
    video = pd.read_csv(tmp_path / "zip.zip.csv")
    np.testing.assert_allclose(video.lat_deg, replay.lat_deg, atol=1e-6)
    np.testing.assert_allclose(video.lon_deg, replay.lon_deg, atol=1e-6)


def _copy(yolo_bundle, tmp_path: Path) -> Path:
    copy = tmp_path / "b.tkb"
    shutil.copytree(yolo_bundle["dir.tkb"], copy)
    return copy


def test_verify_fails_when_an_asset_is_missing_or_altered(yolo_bundle, tmp_path):
    copy = _copy(yolo_bundle, tmp_path)
    asset = copy / "assets/my-aircraft.onnx"
    data = bytearray(asset.read_bytes())
    data[-1] ^= 0xFF
    asset.write_bytes(bytes(data))
    failure = verify_bundle(copy).first_failure
    assert failure is not None and "assets/my-aircraft.onnx" in failure.detail and "altered" in failure.detail
    asset.unlink()
    failure = verify_bundle(copy).first_failure
    assert failure is not None and "assets/my-aircraft.onnx" in failure.detail and "missing" in failure.detail
    result = runner.invoke(app, ["bundle", "verify", str(copy)])
    assert isinstance(result.exception, BundleError) and "assets/my-aircraft.onnx" in str(result.exception)


def test_verify_fails_on_a_setting_that_points_outside_the_bundle(yolo_bundle, tmp_path):
    """A bundle as builds before assets wrote it: the absolute path of a model that has since moved."""
    copy = _copy(yolo_bundle, tmp_path)
    gone = tmp_path / "moved-away.onnx"
    detector = json.loads((copy / "detector.json").read_text())
    detector.update(settings={**detector["settings"], "model": str(gone)}, camera_settings={}, assets=[])
    data = (json.dumps(detector, indent=2) + "\n").encode()
    (copy / "detector.json").write_bytes(data)
    for asset in (copy / "assets").iterdir():
        asset.unlink()
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["files"] = [f for f in manifest["files"] if not f["path"].startswith("assets/")]
    for entry in manifest["files"]:
        if entry["path"] == "detector.json":
            entry.update(sha256=sha256_bytes(data), size_bytes=len(data))
    (copy / "manifest.json").write_text(json.dumps(manifest))
    report = verify_bundle(copy)
    failure = report.first_failure
    assert failure is not None and failure.name == "detector assets"
    assert str(gone) in failure.detail and "no such file" in failure.detail
    assert [c.name for c in report.checks if c.ok][:4] == ["files, checksums and schemas", "models load",
                                                           "model signatures", "smoke inference"]


def test_a_spec_without_file_settings_writes_no_assets_field():
    """detector.json of a bundle without file settings is what a towerkit from before assets reads."""
    from towerkit.detect.spec import DetectorSpec

    data = json.loads(DetectorSpec(backend="contrast", settings={"k_sigma": 7.0}).to_json())
    assert "assets" not in data and DetectorSpec.model_validate(data).assets == ()
