"""One default for the detector's running mean and tiling: `towerkit detect`, a bundle's detector.json and
`towerkit run` all take them from the backend's info (contrast: tiles, mean of 6 frames)."""

from __future__ import annotations

import numpy as np

from towerkit.bundle.detector import DetectorSpec, parse_detector_spec
from towerkit.detect import Detections, DetectorInfo, TiledDetector
from towerkit.detect.run import wrap_detector
from towerkit.detect.temporal import TemporalMean
from towerkit.runtime.detection import CameraDetector, camera_detector


class Recorder:
    def __init__(self, temporal_frames: int = 1) -> None:
        self.info = DetectorInfo(name="recorder", temporal_frames=temporal_frames)
        self.seen: list[np.ndarray] = []

    def __call__(self, frame: np.ndarray) -> Detections:
        self.seen.append(frame.copy())
        return Detections.empty()


def test_cli_wrapping_follows_the_backend_info():
    from towerkit.detect.registry import DetectorRegistry

    contrast = DetectorRegistry().create("contrast")
    wrapped, used = wrap_detector(contrast, "auto")
    assert isinstance(wrapped, TemporalMean) and isinstance(wrapped.detector, TiledDetector)
    assert used == "tiled, mean of 6 frames"
    assert wrap_detector(contrast, "auto", temporal_frames=1)[1] == "tiled"  # --temporal 1 turns it off
    assert wrap_detector(Recorder(), "direct")[1] == "direct"  # a backend asking for nothing gets nothing


def test_bundle_spec_and_runtime_use_the_same_running_mean():
    spec = DetectorSpec()
    assert spec.backend == "contrast" and spec.mode == "roi" and spec.temporal_frames is None
    camera = camera_detector(spec, "wsss-cam1")
    assert camera.temporal is not None and camera.temporal.frames == 6 and camera.mode == "roi"
    off = camera_detector(parse_detector_spec(b'{"temporal_frames": 1}', "detector.json"), "wsss-cam1")
    assert off.temporal is None
    old = parse_detector_spec(b'{"backend": "contrast", "mode": "roi"}', "detector.json")  # bundles made before
    assert old.temporal_frames is None


def test_runtime_feeds_the_backend_the_running_mean():
    backend = Recorder(temporal_frames=3)  # alpha = 2 / (3 + 1) = 0.5
    camera = CameraDetector(backend, DetectorSpec(backend="recorder", mode="direct"))
    frame = np.zeros((4, 4, 3), np.uint8)
    for value in (10, 20, 30):
        frame[:] = value
        camera(frame)
    assert [int(f[0, 0, 0]) for f in backend.seen] == [10, 15, 22]  # 10, 15, 22.5 (rounded to even)
    assert int(frame[0, 0, 0]) == 30  # the caller's frame is untouched
