"""The tracking-mode fast path (issue 15): the running mean evaluated only where the detector reads, frames decoded
to grey for a grey-reading backend, tiles still batched under the runtime's guard. Each is checked against the
plain computation it replaces, on real OpenCV video where video is involved."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.untrained_bundle import approach_boxes, write_clip
from towerkit.detect import Detections, DetectorInfo, TiledDetector
from towerkit.detect.decode import GreySource, grey_source, video_range_lut
from towerkit.detect.registry import DetectorRegistry
from towerkit.detect.spec import DetectorSpec
from towerkit.detect.stage import DetectionStage
from towerkit.detect.temporal import RunningMean
from towerkit.runtime.guard import GuardedBackend


def _read_all(source) -> list[np.ndarray]:
    frames = []
    while True:
        ok, frame = source.read()
        if not ok:
            break
        frames.append(frame)
    source.release()
    return frames


@pytest.fixture(scope="module")
def clip(tmp_path_factory, registry):
    """A real mp4v clip (written and read back by OpenCV) of the aircraft on the approach, 40 frames."""
    boxes = approach_boxes(registry, "wsss-cam1", 40, start_nm=4.0)
    return write_clip(tmp_path_factory.mktemp("fast") / "cam1.mp4", boxes[:, :2], boxes[:, 2], seed=3)


@pytest.mark.parametrize("grey_backend, grey_frames", [(True, True), (True, False), (False, False)])
def test_a_window_of_the_mean_is_the_mean_of_the_window(grey_backend, grey_frames):
    rng = np.random.default_rng(1)
    shape = (90, 130) if grey_frames else (90, 130, 3)
    lazy, whole = RunningMean(4, grey=grey_backend), RunningMean(4, grey=grey_backend)
    frames = [rng.integers(0, 256, shape, dtype=np.uint8) for _ in range(7)]  # more than the ring holds
    for frame in frames:
        lazy_frame, full = lazy.push(frame), whole.push(frame).full()
        for x0, y0, side in ((10, 20, 32), (-8, -5, 40), (110, 70, 48), (0, 0, 200)):  # inside, across the edges
            expected = np.zeros((side, side, *full.shape[2:]), np.uint8)
            ys, xs = max(y0, 0), max(x0, 0)
            part = full[ys:y0 + side, xs:x0 + side]
            expected[ys - y0:ys - y0 + part.shape[0], xs - x0:xs - x0 + part.shape[1]] = part
            assert np.array_equal(lazy_frame.window(x0, y0, side), expected)  # never computed over the frame
    grey = [f if f.ndim == 2 or not grey_backend else
            np.round(f[..., 0] * 0.114 + f[..., 1] * 0.587 + f[..., 2] * 0.299) for f in frames[-4:]]
    exact = np.sum(np.asarray(grey, np.float64), axis=0) / 4.0
    assert np.abs(full.astype(float) - exact).max() <= 1.0  # the mean of the last 4 (grey) frames, rounded
    assert full.shape == ((90, 130) if grey_backend or grey_frames else (90, 130, 3))


def test_grey_decode_matches_the_grey_of_the_bgr_decode(clip):
    import cv2

    bgr = _read_all(cv2.VideoCapture(str(clip)))
    source = grey_source(cv2.VideoCapture(str(clip)))
    assert isinstance(source, GreySource)
    grey = _read_all(source)
    assert len(grey) == len(bgr) == 40 and grey[0].shape == (1080, 1920) and grey[0].dtype == np.uint8
    for g, b in zip(grey[::13], bgr[::13]):
        difference = np.abs(g.astype(int) - cv2.cvtColor(b, cv2.COLOR_BGR2GRAY).astype(int))
        assert difference.max() <= 3 and difference.mean() < 2.0  # luma, video range expanded: the codec's drift
    assert video_range_lut()[16] == 0 and video_range_lut()[235] == 255 and video_range_lut()[128] == 130


def test_grey_source_leaves_other_sources_alone(clip):
    import cv2

    class Frames:
        def read(self):
            return False, None

        def release(self):
            pass

    other = Frames()
    assert grey_source(other) is other
    started = cv2.VideoCapture(str(clip))
    started.read()
    assert grey_source(started) is started  # frames already read as BGR: not switched mid-stream
    started.release()


def test_roi_fast_path_gives_the_boxes_of_the_full_mean_path_on_a_real_video(clip):
    """The stage's lazy mean (ROI windows only; grey decode) against the same stage fed the whole mean frame of
    every frame (temporal off, so nothing is lazy; the mean of as many latest frames as the lazy stage averaged,
    fewer once the aircraft moves fast): the same boxes, bit for bit, and the aircraft followed."""
    import cv2

    frames = _read_all(grey_source(cv2.VideoCapture(str(clip))))
    contrast = DetectorRegistry().create("contrast")
    fast = DetectionStage(contrast, DetectorSpec(mode="roi"))
    plain = DetectionStage(contrast, DetectorSpec(mode="roi", temporal_frames=1))
    mean = RunningMean(6, grey=True)
    passes = []
    for frame in frames:
        latest = fast.mean_frames  # what the lazy stage is about to average
        a = fast(frame)
        b = plain(mean.push(frame, latest).full().copy())
        passes.append(fast.last_pass)
        assert fast.last_pass == plain.last_pass
        assert np.array_equal(a.detections.xywh, b.detections.xywh) and a.chosen == b.chosen
        assert np.array_equal(a.detections.score, b.detections.score)
    assert passes[0] == "full" and passes.count("roi") >= len(frames) - 2
    assert fast(frames[-1]).chosen is not None


def test_grey_and_bgr_frames_give_the_same_boxes_when_the_pixels_agree(clip):
    """A grey-reading backend fed BGR frames converts only the windows it reads; fed the grey of the same frames
    it must find the same boxes."""
    import cv2

    bgr = _read_all(cv2.VideoCapture(str(clip)))[:12]
    contrast = DetectorRegistry().create("contrast")
    from_bgr, from_grey = (DetectionStage(contrast, DetectorSpec(mode="roi")) for _ in range(2))
    for frame in bgr:
        a, b = from_bgr(frame), from_grey(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY))
        assert np.array_equal(a.detections.xywh, b.detections.xywh) and a.chosen == b.chosen


class Batching:
    """A backend that batches: records each call; one box at each tile's centre, plus a box outside the tile in batches."""

    info = DetectorInfo(name="batching", wants_tiling=True)

    def __init__(self) -> None:
        self.calls: list[int] = []

    def __call__(self, image: np.ndarray) -> Detections:
        self.calls.append(1)
        return Detections(np.array([[image.shape[1] / 2, image.shape[0] / 2, 4.0, 2.0]]), np.array([0.9]))

    def detect_batch(self, images: list[np.ndarray]) -> list[Detections]:
        self.calls.append(len(images))
        out = [Detections(np.array([[i.shape[1] / 2, i.shape[0] / 2, 4.0, 2.0], [-50.0, 1.0, 1.0, 1.0]]),
                          np.array([0.9, 0.5])) for i in images]
        return out


def test_the_guard_keeps_tiles_batched_and_checks_every_tile():
    backend = Batching()
    guarded = GuardedBackend(backend, deadline_s=5.0, name="cam")
    try:
        found = TiledDetector(guarded).detect(np.zeros((1080, 1920, 3), np.uint8))
    finally:
        guarded.close()
    assert backend.calls[0] == 6  # the six 640-px tiles of a 1080p frame in one call
    assert guarded.rejected_boxes == 6  # each tile's box outside it discarded
    assert len(found) > 0 and np.isfinite(found.xywh).all()
    plain = GuardedBackend(DetectorRegistry().create("contrast"), 1.0)
    assert not hasattr(plain, "detect_batch")
    plain.close()
