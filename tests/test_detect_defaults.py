"""One default for the detector's running mean and tiling: `towerkit detect`, a bundle's detector.json and
`towerkit run` all build the same stage from a DetectorSpec and take them from the backend's info (contrast:
tiles, mean of 6 frames)."""

from __future__ import annotations

import numpy as np

from towerkit.bundle.detector import parse_detector_spec
from towerkit.detect import Detections, DetectorInfo
from towerkit.detect.spec import DetectorSpec
from towerkit.detect.stage import DetectionStage, detection_stage


class Recorder:
    def __init__(self, temporal_frames: int = 1) -> None:
        self.info = DetectorInfo(name="recorder", temporal_frames=temporal_frames)
        self.seen: list[np.ndarray] = []

    def __call__(self, frame: np.ndarray) -> Detections:
        self.seen.append(frame.copy())
        return Detections.empty()


def test_cli_stage_follows_the_backend_info():
    from towerkit.detect.registry import DetectorRegistry

    contrast = DetectorRegistry().create("contrast")
    stage = DetectionStage(contrast, DetectorSpec(mode="auto"))
    assert stage.tiled is not None and stage.temporal is not None and stage.temporal.frames == 6
    assert stage.description == "tiled, mean of 6 frames"
    assert DetectionStage(contrast, DetectorSpec(mode="auto", temporal_frames=1)).description == "tiled"  # --temporal 1
    assert DetectionStage(Recorder(), DetectorSpec(mode="direct")).description == "direct"  # asks for nothing


def test_bundle_spec_and_runtime_use_the_same_running_mean():
    spec = DetectorSpec()
    assert spec.backend == "contrast" and spec.mode == "roi" and spec.temporal_frames is None
    camera = detection_stage(spec, "wsss-cam1")
    assert camera.temporal is not None and camera.temporal.frames == 6 and camera.mode == "roi"
    off = detection_stage(parse_detector_spec(b'{"temporal_frames": 1}', "detector.json"), "wsss-cam1")
    assert off.temporal is None
    old = parse_detector_spec(b'{"backend": "contrast", "mode": "roi"}', "detector.json")  # bundles made before
    assert old.temporal_frames is None


def test_bundles_with_the_unread_max_jump_px_still_load():
    """Bundles built before one stage served detect and the runtime carry roi.max_jump_px, which nothing read."""
    old = parse_detector_spec(b'{"roi": {"full_every_n_frames": 3, "max_jump_px": 40.0}}', "detector.json")
    assert old.roi.full_every_n_frames == 3 and old.roi.gate_px == 60.0
    assert "max_jump_px" not in old.to_json().decode()


def test_runtime_feeds_the_backend_the_running_mean():
    backend = Recorder(temporal_frames=3)
    camera = DetectionStage(backend, DetectorSpec(backend="recorder", mode="direct"))
    frame = np.zeros((4, 4, 3), np.uint8)
    for value in (10, 20, 30):
        frame[:] = value
        camera(frame)
    assert [int(f[0, 0, 0]) for f in backend.seen] == [10, 15, 20]  # the mean of the last (at most) 3 frames
    assert int(frame[0, 0, 0]) == 30  # the caller's frame is untouched
