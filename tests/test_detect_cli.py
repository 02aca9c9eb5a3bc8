"""`towerkit detect`, `detect-eval` and `detectors list` end to end on a real (small) OpenCV video file."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from towerkit.detect.run import detect_video
from towerkit.detect.spec import DetectorSpec
from towerkit.detect.synthetic import SyntheticAircraft, sky_frame
from towerkit.errors import DataError

TOWERKIT = Path(sys.executable).with_name("towerkit")
FRAMES = 12


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> tuple[Path, Path]:
    """A 12-frame 640 x 360 mp4v clip of one aircraft crossing the sky, and its truth CSV."""
    import cv2

    folder = tmp_path_factory.mktemp("clip")
    video, truth_path = folder / "cam.mp4", folder / "truth.csv"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (640, 360))
    rows = []
    for i in range(FRAMES):
        frame, boxes = sky_frame(640, 360, [SyntheticAircraft(200.0 + 10 * i, 150.0, 30.0, 120.0)],
                                 horizon_row=300.0, noise_sigma=1.0, seed=i)
        writer.write(frame)
        x, y, w, h = boxes[0]
        rows.append({"frame": i, "camera_id": "cam", "dtt_nm": 9.0 - 0.5 * i, "visible": 1, "true_x_px": x,
                     "true_y_px": y, "true_w_px": w, "true_h_px": h})
    writer.release()
    pd.DataFrame(rows).to_csv(truth_path, index=False)
    return video, truth_path


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(TOWERKIT), *args], capture_output=True, text=True)


def test_oracle_through_the_cli_reproduces_the_truth_and_scores_perfectly(clip, tmp_path):
    video, truth = clip
    out = tmp_path / "det.csv"
    result = run("detect", str(video), "--camera", "cam", "--detector", "oracle", "--setting", f"truth_csv={truth}",
                 "--setting", "camera_id=cam", "--setting", "noise=none", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert f"{FRAMES} boxes in {FRAMES}/{FRAMES} frames" in result.stdout
    dets = pd.read_csv(out)
    assert list(dets.columns) == ["frame", "t_s", "camera_id", "x_px", "y_px", "w_px", "h_px", "score", "class_id"]
    expected = pd.read_csv(truth)
    np.testing.assert_allclose(dets[["x_px", "y_px", "w_px", "h_px"]], expected.filter(like="true_"), atol=1e-4)
    np.testing.assert_allclose(dets.t_s, np.arange(FRAMES) / 30.0, atol=1e-4)
    scored = run("detect-eval", "--detections", str(out), "--truth", str(truth), "--csv", str(tmp_path / "s.csv"))
    assert scored.returncode == 0, scored.stderr
    table = pd.read_csv(tmp_path / "s.csv").set_index("bin_nm")
    assert table.loc["all", "recall"] == 1.0 and table.loc["all", "centre_err_median_px"] < 1e-3
    assert table.loc["(6,8]", "frames"] == 4 and table.loc["all", "false_detections"] == 0


def test_contrast_detector_on_the_compressed_clip(clip, tmp_path):
    video, truth = clip
    # the synthetic aircraft moves 10 px a frame (far faster than one on final), so no running mean here
    run_info = detect_video(video, "cam", DetectorSpec(mode="tiled", temporal_frames=1), tmp_path / "det.csv")
    assert (run_info.frames, run_info.mode) == (FRAMES, "tiled")
    default = detect_video(video, "cam", DetectorSpec(mode="auto"), tmp_path / "d4.csv", max_frames=2)
    assert default.mode == "tiled, mean of 6 frames"  # contrast's own defaults: tiles and a mean of 6 frames
    dets = pd.read_csv(tmp_path / "det.csv")
    expected = pd.read_csv(truth)
    merged = dets.merge(expected, on="frame")
    error = np.hypot(merged.x_px - merged.true_x_px, merged.y_px - merged.true_y_px)
    assert run_info.frames_with_boxes == FRAMES and len(dets) == FRAMES
    assert np.median(error) < 1.0


def test_detectors_list_shows_every_backend():
    result = run("detectors", "list")
    assert result.returncode == 0
    for name in ("contrast", "motion", "onnx-yolo", "oracle"):
        assert name in result.stdout


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["detect", "missing.mp4", "--camera", "c", "--out", "x.csv"], "video missing.mp4 does not exist"),
        (["detect", "{video}", "--camera", "c", "--detector", "nope", "--out", "{tmp}/x.csv"],
         "unknown detector 'nope'; available:"),
        (["detect", "{video}", "--camera", "c", "--setting", "k_sigma", "--out", "{tmp}/x.csv"], "key=value"),
        (["detect", "{video}", "--camera", "c", "--setting", "kernel=3", "--out", "{tmp}/x.csv"],
         "rejected settings"),
        (["detect-eval", "--detections", "{truth}", "--truth", "{truth}"], "detections CSV lacks column"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(clip, tmp_path, args, expected):
    video, truth = clip
    args = [a.format(video=video, truth=truth, tmp=tmp_path) for a in args]
    result = run(*args)
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0] and "Traceback" not in result.stderr, result.stderr


def test_an_unreadable_video_is_a_data_error(tmp_path):
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video")
    with pytest.raises(DataError, match="bad.mp4"):
        detect_video(bad, "c", DetectorSpec(), tmp_path / "x.csv")
