"""Temporal integration (the stage's running mean) and the detection modes of the one detection stage."""

from __future__ import annotations

import numpy as np
import pytest

from towerkit.detect import Detections, DetectorInfo, TiledDetector
from towerkit.detect.registry import DetectorRegistry
from towerkit.detect.spec import DetectorSpec
from towerkit.detect.stage import DetectionStage, resolve_mode
from towerkit.detect.synthetic import SyntheticAircraft, sky_frame
from towerkit.detect.temporal import RunningMean
from towerkit.errors import DetectorError


class Recorder:
    info = DetectorInfo(name="recorder", wants_tiling=True)

    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    def __call__(self, frame: np.ndarray) -> Detections:
        self.seen.append(frame.copy())
        return Detections.empty()


def test_running_mean_is_the_mean_of_the_last_frames_rounded():
    recorder = Recorder()
    mean = DetectionStage(recorder, DetectorSpec(mode="direct", temporal_frames=3))
    buffer = np.zeros((2, 3, 3), np.uint8)
    for value in (10, 21, 31, 100, 0):
        buffer[:] = value  # the same buffer refilled, as a video reader may do
        mean(buffer)
    # 10, 15.5, 20.67, 50.67, 43.67: the last 3 frames (fewer at the start), halves rounded up
    assert [int(f[0, 0, 0]) for f in recorder.seen] == [10, 16, 21, 51, 44]
    mean(np.full((4, 4, 3), 7, np.uint8))  # a new frame size starts over
    assert int(recorder.seen[-1][0, 0, 0]) == 7
    assert mean.description == "direct, mean of 3 frames"
    with pytest.raises(DetectorError, match="1 \\(off\\) to 64"):
        RunningMean(frames=0)


def test_averaging_finds_a_faint_aircraft_one_frame_misses():
    contrast = DetectorRegistry().create("contrast")
    # drawn 10 grey levels darker than the sky (its thin parts much less), noise sigma 3: lost in single frames,
    # clear in the mean of 8 (noise / 2.8)
    planes = [SyntheticAircraft(900.0, 400.0, 14.0, 200.0 - 10.0)]
    frames = [sky_frame(aircraft=planes, seed=s, noise_sigma=3.0, sky_top=200.0, sky_bottom=200.0)[0]
              for s in range(8)]
    # only what may start a track: the textured ground below the horizon is clutter that can only continue one
    sky = contrast.info.continuation_score
    single = [int((contrast(f).score >= sky).sum()) for f in frames]
    mean = DetectionStage(contrast, DetectorSpec(mode="direct", temporal_frames=8))
    found = [mean(f).detections for f in frames][-1]
    found = found.filter(found.score >= sky)
    assert sum(single) == 0
    assert len(found) == 1 and np.linalg.norm(found.xywh[0, :2] - [900.0, 400.0]) < 1.5  # faint fin: ~1 px low


def test_stage_modes():
    recorder = Recorder()
    auto = DetectionStage(recorder, DetectorSpec(mode="auto"))
    assert auto.mode == "tiled" and isinstance(auto.tiled, TiledDetector)  # wants_tiling
    direct = DetectionStage(recorder, DetectorSpec(mode="direct"))
    assert direct.tiled is None and direct.temporal is None
    direct(np.zeros((8, 8, 3), np.uint8))
    assert direct.last_pass == "direct" and recorder.seen[-1].shape == (8, 8, 3)  # the backend saw the whole frame
    assert DetectionStage(recorder, DetectorSpec(mode="roi")).mode == "roi"
    assert DetectionStage(recorder, DetectorSpec(mode="tiled", temporal_frames=4)).description == "tiled, mean of 4 frames"
    with pytest.raises(DetectorError, match="unknown detection mode"):
        resolve_mode(recorder, "sideways")


def test_the_mean_of_only_the_latest_frames_on_request():
    mean = RunningMean(frames=4, grey=True)
    for value in (10, 20, 30, 40, 50, 60):  # the ring now holds 30, 40, 50, 60 (wrapped)
        got = mean.push(np.full((2, 2), value, np.uint8), latest=2)
    assert int(got.full()[0, 0]) == 55  # (50 + 60) / 2
    assert int(mean.push(np.full((2, 2), 70, np.uint8)).full()[0, 0]) == 55  # all four: 40..70
    assert int(mean.push(np.full((2, 2), 80, np.uint8), latest=1).window(0, 0, 2)[0, 0]) == 80
    assert int(mean.push(np.full((2, 2), 90, np.uint8), latest=99).full()[0, 0]) == 75  # at most what it holds


def test_a_fast_aircraft_is_not_smeared_by_the_running_mean():
    from tests.test_detect_tiling import BlobDetector, extent_box, frame_with

    # near the threshold an aircraft crosses pixels a frame: the mean of 6 frames would draw its box 15 px wide
    # and 7 px behind; the stage averages only as many frames as keep the smear within 1 px
    stage = DetectionStage(BlobDetector(), DetectorSpec(mode="roi", temporal_frames=6))
    for k in range(45):
        result = stage(frame_with([(500 + 3 * k, 400, 12, 6)]))
    assert stage.mean_frames == 1  # once followed for 30 frames
    np.testing.assert_allclose(result.chosen_xywh, extent_box(500 + 3 * 44, 400, 12, 6))
    slow = DetectionStage(BlobDetector(), DetectorSpec(mode="roi", temporal_frames=6))
    for k in range(45):
        # 0.1 px a frame with a pixel of jitter every other frame (a detector's centre noise): the whole mean
        slow(frame_with([(500 + k // 10 + k % 2, 400, 12, 6)]))
    assert slow.mean_frames == 6
