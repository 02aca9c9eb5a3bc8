"""The runtime's per-camera detection threads (issue 15): every camera's stage sees its frames in order, the
cameras' detectors run at the same time, and the rows come out in frame order."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from benchmarks.untrained_bundle import make_run
from towerkit.detect import Detections, DetectorInfo
from towerkit.detect.spec import DetectorSpec

CAMERAS = ("wsss-cam1", "wsss-cam2")
FRAMES = 24
STATE: dict = {}


class Ordered:
    """Reads the frame index written into the frame's first pixel; waits at a barrier both cameras' detectors must
    reach for the same frame-set, so detection done one camera after the other breaks it (a failed frame)."""

    info = DetectorInfo(name="ordered")

    def __init__(self, camera_id: str) -> None:
        self.camera_id = camera_id

    def __call__(self, image: np.ndarray) -> Detections:
        index = int(image[0, 0, 0]) + 256 * int(image[0, 0, 1])
        STATE["seen"][self.camera_id].append(index)
        STATE["barrier"].wait()
        return Detections(np.array([[900.0 + index, 500.0, 12.0, 4.0]]), np.array([0.9]))


def create(camera_id: str = "") -> Ordered:
    return Ordered(camera_id)


class Frames:
    """A frame source: FRAMES 1080p BGR frames numbered in their first pixel."""

    def __init__(self) -> None:
        self.index = 0

    def read(self):
        if self.index >= FRAMES:
            return False, None
        frame = np.zeros((1080, 1920, 3), np.uint8)
        frame[0, 0, :2] = self.index % 256, self.index // 256
        self.index += 1
        return True, frame

    def release(self) -> None:
        pass


@pytest.fixture(scope="module")
def bundle(tmp_path_factory, registry):
    from towerkit.bundle import open_bundle
    from towerkit.export import build_bundle

    root = tmp_path_factory.mktemp("workers")
    return open_bundle(build_bundle(make_run(root / "run", registry), root / "WSSS-02L.tkb").path)


def test_each_camera_detects_its_frames_in_order_on_its_own_thread_in_parallel(bundle, tmp_path):
    from towerkit.runtime import RuntimeConfig, open_sink
    from towerkit.runtime.loop import run_sources

    STATE.update(seen={c: [] for c in CAMERAS}, barrier=threading.Barrier(len(CAMERAS), timeout=10.0))
    spec = DetectorSpec(backend=f"{__name__}:create", mode="direct", temporal_frames=1,
                        camera_settings={c: {"camera_id": c} for c in CAMERAS})
    rows, notes = [], []
    summary = run_sources(bundle, {c: Frames() for c in CAMERAS}, [open_sink(tmp_path / "tracks.csv", False)],
                          RuntimeConfig(detector=spec), notes.append, on_row=rows.append)
    assert summary.detector_failures == {}, notes  # the barrier held: both cameras detected at the same time
    assert {c: STATE["seen"][c] for c in CAMERAS} == {c: list(range(FRAMES)) for c in CAMERAS}
    assert [row.frame for row in rows] == list(range(FRAMES)) and summary.frames == FRAMES
    assert summary.passes == {"direct": FRAMES * len(CAMERAS)}
