"""Tiling (the paper's auto-segmentation), ROI mode and the ROI tracker, with a synthetic blob detector.

The blob detector thresholds dark pixels and boxes each connected blob by its pixel extent, so it sees only the
part of an object inside the image it is given: an aircraft on a tile seam comes back in two halves unless the
second pass looks again. That is what makes the seam tests able to fail.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from towerkit.detect import Detections, TiledDetector, TilingConfig
from towerkit.detect.roi import RoiConfig
from towerkit.detect.spec import DetectorSpec
from towerkit.detect.stage import DetectionStage
from towerkit.detect.tiling import centred_origin, crop_window, downsample, pad_to_multiple, tile_origins, tiles

SKY = 200
#: Hand an aircraft on in the frame it is first seen (the default waits for a second one): these tests follow
#: boxes frame by frame.
AT_ONCE = RoiConfig(confirm_frames=1)


class BlobDetector:
    """Dark blobs (< 128) of at least 4 px, boxed by pixel extent; counts calls and image sizes."""

    def __init__(self) -> None:
        self.calls: list[tuple[int, int]] = []

    def __call__(self, image: np.ndarray) -> Detections:
        import cv2

        self.calls.append(image.shape[:2])
        mask = (image[:, :, 1] < 128).astype(np.uint8)
        n, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        rows = [s for s in stats[1:] if s[4] >= 4]
        if not rows:
            return Detections.empty()
        s = np.array(rows, dtype=np.float64)
        return Detections(np.column_stack([s[:, 0] + (s[:, 2] - 1) / 2, s[:, 1] + (s[:, 3] - 1) / 2, s[:, 2], s[:, 3]]),
                          np.full(len(s), 0.9))


def frame_with(rects, height=1080, width=1920) -> np.ndarray:
    """A bright frame with dark rectangles (x0, y0, w, h) in pixels."""
    frame = np.full((height, width, 3), SKY, dtype=np.uint8)
    for x0, y0, w, h in rects:
        frame[y0:y0 + h, x0:x0 + w] = 30
    return frame


def extent_box(x0, y0, w, h) -> list[float]:
    return [x0 + (w - 1) / 2, y0 + (h - 1) / 2, w, h]


# pure geometry ------------------------------------------------------------------------------------------------
def test_paper_frame_is_padded_to_six_tiles_with_black_bottom():
    frame = frame_with([])
    padded = pad_to_multiple(frame, 640)
    assert padded.shape == (1280, 1920, 3)
    assert (padded[1080:] == 0).all() and (padded[:1080] == frame).all()
    assert tile_origins(1280, 1920, 640) == [(0, 0), (640, 0), (1280, 0), (0, 640), (640, 640), (1280, 640)]
    views = list(tiles(padded, 640))
    assert len(views) == 6 and all(np.shares_memory(v, padded) for _, _, v in views)
    assert all(not v.flags.writeable for _, _, v in views)


@settings(max_examples=60, deadline=None)
@given(height=st.integers(1, 300), width=st.integers(1, 300), tile=st.integers(32, 128))
def test_tiles_cover_the_frame_exactly_once(height, width, tile):
    frame = np.random.default_rng(height * 1000 + width).integers(1, 255, (height, width, 3), dtype=np.uint8)
    padded = pad_to_multiple(frame, tile)
    assert padded.shape[0] % tile == 0 and padded.shape[1] % tile == 0
    assert padded.shape[0] - height < tile and padded.shape[1] - width < tile
    count = np.zeros(padded.shape[:2], dtype=np.int64)
    for x0, y0, view in tiles(padded, tile):
        assert view.shape == (tile, tile, 3)
        count[y0:y0 + tile, x0:x0 + tile] += 1
    assert (count == 1).all()
    np.testing.assert_array_equal(padded[:height, :width], frame)
    assert padded[height:].sum() == 0 and padded[:, width:].sum() == 0


@settings(max_examples=100, deadline=None)
@given(cx=st.floats(-50, 2000), cy=st.floats(-50, 1200), side=st.sampled_from([64, 256, 640, 1280]))
def test_centred_window_stays_inside_and_centred_when_it_can(cx, cy, side):
    x0, y0 = centred_origin(cx, cy, side, 1920, 1080)
    assert 0 <= x0 <= max(1920 - side, 0) and 0 <= y0 <= max(1080 - side, 0)
    if side / 2 <= cx <= 1920 - side / 2:
        assert abs(x0 + side / 2 - cx) <= 1.0


def test_crop_window_is_a_view_inside_and_a_black_padded_copy_outside():
    frame = np.arange(10 * 12 * 3, dtype=np.uint8).reshape(10, 12, 3)
    inside = crop_window(frame, 2, 3, 5)
    assert np.shares_memory(inside, frame) and not inside.flags.writeable
    outside = crop_window(frame, 8, 6, 6)
    assert outside.shape == (6, 6, 3) and not np.shares_memory(outside, frame)
    np.testing.assert_array_equal(outside[:4, :4], frame[6:10, 8:12])
    assert outside[4:].sum() == 0 and outside[:, 4:].sum() == 0


def test_downsample_is_the_rounded_block_mean():
    image = np.array([[[0], [2], [10], [10]], [[1], [2], [10], [11]]], dtype=np.uint8)
    np.testing.assert_array_equal(downsample(image, 2)[..., 0], [[1, 10]])  # (0+2+1+2)/4 = 1.25, 41/4 = 10.25


# the wrapper ------------------------------------------------------------------------------------------------
SEAM_CASES = {
    "vertical seam": (632, 300, 17, 9),
    "horizontal seam": (900, 634, 21, 11),
    "four-tile corner": (1275, 636, 11, 7),
}


@pytest.mark.parametrize("rect", SEAM_CASES.values(), ids=SEAM_CASES.keys())
def test_aircraft_on_a_seam_is_found_once_with_its_mid_tile_box(rect):
    frame = frame_with([rect])
    found = TiledDetector(BlobDetector())(frame)
    np.testing.assert_array_equal(found.xywh, [extent_box(*rect)])
    # the same aircraft moved well inside a tile gives the same box, moved by the same amount
    x0, y0, w, h = rect
    mid = TiledDetector(BlobDetector())(frame_with([(x0 - 300, y0 - 200, w, h)]))
    np.testing.assert_array_equal(mid.xywh, [extent_box(x0 - 300, y0 - 200, w, h)])


def test_without_the_second_pass_a_seam_aircraft_comes_back_in_pieces():
    rect = SEAM_CASES["vertical seam"]
    found = TiledDetector(BlobDetector(), TilingConfig(second_pass=False))(frame_with([rect]))
    assert len(found) == 2
    np.testing.assert_array_equal(np.sort(found.xywh[:, 2]), [8, 9])  # 632..639 and 640..648


def test_several_aircraft_at_once_including_one_on_a_seam():
    rects = [(100, 100, 9, 4), (637, 500, 12, 6), (1500, 900, 40, 15), (1700, 200, 5, 3)]
    found = TiledDetector(BlobDetector())(frame_with(rects))
    expected = sorted(extent_box(*r) for r in rects)
    np.testing.assert_array_equal(sorted(found.xywh.tolist()), expected)


def test_box_larger_than_a_tile_is_found_whole_on_a_downsampled_double_tile():
    rect = (1000, 600, 700, 120)  # 700 px wide: cut by every 640-px window
    detector = BlobDetector()
    found = TiledDetector(detector)(frame_with([rect]))
    assert len(found) == 1
    np.testing.assert_allclose(found.xywh[0], extent_box(*rect), atol=1.0)
    assert (640, 640) in detector.calls  # the 1280 window went in as 640 x 640


def test_boxes_in_the_padding_are_dropped():
    # the blob detector sees the black padding (rows 1080..1279) as a huge dark blob: it must not come out
    found = TiledDetector(BlobDetector())(frame_with([(300, 300, 8, 4)]))
    np.testing.assert_array_equal(found.xywh, [extent_box(300, 300, 8, 4)])


def test_frames_are_never_written_and_tiles_are_read_only():
    frame = frame_with([(632, 300, 17, 9), (100, 1070, 8, 5)])
    before = frame.copy()

    def writer(image: np.ndarray) -> Detections:
        image[0, 0] = 0  # a misbehaving detector
        return Detections.empty()

    with pytest.raises(ValueError, match="read-only"):
        TiledDetector(writer)(frame)
    tiled = TiledDetector(BlobDetector())
    tiled(frame)
    tiled.detect(frame, hints=[(640, 304)])
    np.testing.assert_array_equal(frame, before)


def test_full_pass_is_deterministic():
    frame = frame_with([(632, 300, 17, 9), (639, 635, 6, 10), (1500, 900, 40, 15)])
    first = TiledDetector(BlobDetector())(frame)
    assert all(TiledDetector(BlobDetector())(frame) == first for _ in range(3))


def test_roi_mode_runs_only_small_tiles_around_hints():
    rects = [(700, 400, 12, 6), (1400, 300, 9, 4)]
    frame = frame_with(rects)
    detector = BlobDetector()
    tiled = TiledDetector(detector, TilingConfig(roi_tile_px=128))
    found = tiled.detect(frame, hints=[(703.0, 401.0), (1405.0, 303.0, 9.0, 4.0)])
    assert tiled.last_pass == "roi"
    assert detector.calls == [(128, 128), (128, 128)]
    np.testing.assert_array_equal(sorted(found.xywh.tolist()), sorted(extent_box(*r) for r in rects))


def test_a_large_box_gets_a_window_it_fills_at_most_one_percent_of():
    # a backend's adaptive threshold reads its window's statistics, so a window must stay mostly sky: the hint
    # of a 60 x 20 aircraft (1.8 % of a 256-px window) is looked for in a 640-px tile, a 110 x 40 one (1.1 % of it)
    # in the 2x downsampled 1280-px window, a 30 x 10 one in the ROI tile
    for (w, h), calls in (((30, 10), [(256, 256)]), ((60, 20), [(640, 640)]), ((110, 40), [(640, 640)])):
        frame = frame_with([(900, 500, w, h)])
        detector = BlobDetector()
        tiled = TiledDetector(detector, TilingConfig())
        found = tiled.detect(frame, hints=[(900 + w / 2, 500 + h / 2, w, h)])
        assert tiled.last_pass == "roi" and detector.calls == calls, (w, h, detector.calls)
        scale = 2 if w == 110 else 1
        np.testing.assert_allclose(found.xywh[0, 2:], [w, h], atol=scale)
    assert TilingConfig().max_box_area_fraction == 0.01


def test_roi_mode_falls_back_to_full_tiling_after_a_miss():
    frame = frame_with([(700, 400, 12, 6)])
    detector = BlobDetector()
    tiled = TiledDetector(detector, TilingConfig(roi_tile_px=128))
    found = tiled.detect(frame, hints=[(200.0, 200.0)])  # nothing there
    assert tiled.last_pass == "full"
    assert (640, 640) in detector.calls
    np.testing.assert_array_equal(found.xywh, [extent_box(700, 400, 12, 6)])


def test_roi_stage_follows_a_moving_aircraft_and_reacquires_after_a_jump():
    stage = DetectionStage(BlobDetector(), DetectorSpec(mode="roi", tiling=TilingConfig(roi_tile_px=96), roi=AT_ONCE))
    passes, boxes = [], []
    for i in range(6):
        x = 500 + 9 * i  # 9 px per frame: the constant-velocity prediction keeps it centred
        result = stage(frame_with([(x, 400 - 2 * i, 10, 5)]))
        boxes.append(result.detections.xywh)
        passes.append(stage.last_pass)
        np.testing.assert_array_equal(result.chosen_xywh, extent_box(x, 400 - 2 * i, 10, 5))
    assert passes == ["full"] + ["roi"] * 5
    for i, got in enumerate(boxes):
        np.testing.assert_array_equal(got, [extent_box(500 + 9 * i, 400 - 2 * i, 10, 5)])
    np.testing.assert_allclose(stage.selector.predict()[:2], extent_box(500 + 9 * 6, 400 - 12, 10, 5)[:2])
    jumped = stage(frame_with([(1500, 800, 10, 5)]))
    assert stage.last_pass == "full"
    np.testing.assert_array_equal(jumped.detections.xywh, [extent_box(1500, 800, 10, 5)])
    np.testing.assert_array_equal(jumped.chosen_xywh, extent_box(1500, 800, 10, 5))  # nothing else: a new track


def test_a_box_the_frame_edge_cuts_is_followed_but_not_handed_on():
    # an aircraft leaving the frame: its box is the frame's edge, not its span, so the stage reports no box
    # (StageResult.cut) while it keeps following it, and hands it on again once it is whole
    stage = DetectionStage(BlobDetector(), DetectorSpec(mode="roi", tiling=TilingConfig(roi_tile_px=96), roi=AT_ONCE))
    whole = stage(frame_with([(1890, 400, 20, 6)]))
    np.testing.assert_array_equal(whole.chosen_xywh, extent_box(1890, 400, 20, 6))
    cut = stage(frame_with([(1903, 400, 15, 6)]))  # the frame ends at column 1919: 2 px short of it
    assert cut.chosen is None and cut.cut and len(cut.detections) == 1
    assert stage.selector.predict() is not None  # still followed
    back = stage(frame_with([(1890, 400, 20, 6)]))
    assert not back.cut and back.chosen is not None


def test_once_the_aircraft_has_left_the_frame_no_clutter_continues_it():
    stage = DetectionStage(BlobDetector(), DetectorSpec(mode="roi", tiling=TilingConfig(roi_tile_px=96), roi=AT_ONCE))
    for x in (1860, 1880, 1900):  # leaving to the right at 20 px a frame
        stage(frame_with([(x, 400, 12, 6)]))
    assert stage.selector.predict()[0] > 1919.5  # next: its centre past the frame's edge
    stage(frame_with([(1860, 420, 12, 6)]))  # something near where it left, within its gate
    # the aircraft was forgotten when its prediction left the frame, so that blob started a new track
    np.testing.assert_allclose(stage.selector.predict()[:2], extent_box(1860, 420, 12, 6)[:2])


def test_after_an_aircraft_has_left_a_new_one_needs_two_frames_and_a_lone_blob_never_counts():
    # what the contrast backend asks for (DetectorInfo.confirm_frames); the blob detector asks for nothing
    assert DetectionStage(BlobDetector(), DetectorSpec(mode="roi")).selector.confirm_frames == 1
    twice = RoiConfig(confirm_frames=2)
    stage = DetectionStage(BlobDetector(), DetectorSpec(mode="roi", tiling=TilingConfig(roi_tile_px=96), roi=twice))
    assert stage(frame_with([(1880, 400, 12, 6)])).chosen is not None  # the stream's first aircraft: at once
    for x in (1895, 1910):
        stage(frame_with([(x, 400, 12, 6)]))  # leaving the view to the right
    stage(frame_with([]))  # its predicted centre is past the edge: forgotten
    assert stage(frame_with([(900, 200, 6, 4)])).chosen is None  # a stray blob: a candidate only
    assert stage(frame_with([])).chosen is None and stage.selector.predict() is None  # dropped at its first miss
    assert stage(frame_with([(500, 400, 12, 6)])).chosen is None  # a new aircraft: seen once
    second = stage(frame_with([(503, 400, 12, 6)]))
    np.testing.assert_array_equal(second.chosen_xywh, extent_box(503, 400, 12, 6))  # and again: handed on


def test_roi_stage_looks_only_around_the_aircraft_not_at_other_blobs():
    """A second blob seen in the acquiring full pass is not followed: the ROI tile is the chosen aircraft's only."""
    stage = DetectionStage(BlobDetector(), DetectorSpec(mode="roi", tiling=TilingConfig(roi_tile_px=96), roi=AT_ONCE))
    blobs = [(500, 400, 12, 6), (1500, 300, 10, 5)]  # equal scores: the first box is chosen
    first = stage(frame_with(blobs))
    assert stage.last_pass == "full" and len(first.detections) == 2
    chosen = first.chosen_xywh
    second = stage(frame_with(blobs))
    assert stage.last_pass == "roi" and len(second.detections) == 1
    np.testing.assert_array_equal(second.chosen_xywh, chosen)


def test_contrast_detector_finds_a_seam_aircraft_once():
    from towerkit.detect.registry import create_detector
    from towerkit.detect.synthetic import SyntheticAircraft, sky_frame

    frame, truth = sky_frame(aircraft=[SyntheticAircraft(640.3, 400.2, 24.0)], seed=3)
    contrast = create_detector("contrast")
    tiled = TiledDetector(contrast)(frame)
    whole = contrast(frame)
    assert len(tiled) == 1
    np.testing.assert_allclose(tiled.xywh, whole.xywh, atol=1e-9)
    assert np.linalg.norm(tiled.xywh[0, :2] - truth[0, :2]) < 0.5


# overlap slicing (SAHI-style) and the second-pass cap ------------------------------------------------------------
def test_overlapping_slices_cover_the_frame_without_padding():
    from towerkit.detect.tiling import overlapping_origins

    origins = overlapping_origins(1080, 1920, 640, 0.25)
    xs, ys = sorted({x for x, _ in origins}), sorted({y for _, y in origins})
    assert xs == [0, 480, 960, 1280] and ys == [0, 440]  # stride 480; the last slice ends on the edge
    covered = np.zeros((1080, 1920), bool)
    for x0, y0 in origins:
        covered[y0:y0 + 640, x0:x0 + 640] = True
    assert covered.all()
    assert overlapping_origins(300, 500, 640, 0.2) == [(0, 0)]


def test_overlap_slicing_finds_a_seam_aircraft_whole_without_a_second_pass():
    seam = (620, 300, 40, 12)  # straddles x = 640, the grid's first seam
    frame = frame_with([seam])
    grid = TiledDetector(BlobDetector(), TilingConfig(second_pass=False))(frame)
    assert len(grid) == 2  # the plain grid without its second pass returns the two halves
    blob = BlobDetector()
    sliced = TiledDetector(blob, TilingConfig(second_pass=False, overlap_frac=0.25))(frame)
    np.testing.assert_allclose(sliced.xywh, [extent_box(*seam)])
    assert len(blob.calls) == 8 and set(blob.calls) == {(640, 640)}


def test_second_pass_opens_at_most_max_windows():
    rects = [(50 + 150 * i, 100 + 60 * i, 12, 6) for i in range(8)]
    blob = BlobDetector()
    TiledDetector(blob, TilingConfig(max_windows=2, merge_windows=False))(frame_with(rects))
    assert len(blob.calls) == 6 + 2


def test_overlapping_second_pass_windows_are_merged_with_the_same_boxes():
    """A cluster of hits (clutter, a formation) inside one 640 px window costs one second-pass call, not one per
    hit, and finds exactly the boxes the unmerged second pass finds; a hit at a seam still gets its own window."""
    cluster = [(300 + 40 * i, 300 + 25 * (i % 3), 10, 5) for i in range(6)]  # within 230 x 60 px
    seam = (635, 800, 12, 6)  # cut by the x = 640 seam: its own window looks at it whole
    frame = frame_with([*cluster, seam])
    unmerged_blob, merged_blob = BlobDetector(), BlobDetector()
    unmerged = TiledDetector(unmerged_blob, TilingConfig(merge_windows=False))
    merged = TiledDetector(merged_blob, TilingConfig())
    want, got = unmerged(frame), merged(frame)
    np.testing.assert_array_equal(sorted(got.xywh.tolist()), sorted(want.xywh.tolist()))
    np.testing.assert_array_equal(sorted(got.xywh.tolist()), sorted(extent_box(*r) for r in [*cluster, seam]))
    assert unmerged.last_windows == 7 and len(unmerged_blob.calls) == 6 + 7  # one per hit (one for the seam's halves)
    assert merged.last_windows == len(merged_blob.calls) - 6 < 4
    # a hit too close to the edge of the window opened for another one is not merged into it
    far = frame_with([(300, 300, 10, 5), (300, 625, 10, 5)])  # each 10 px from the other's window edge, less
    spread = TiledDetector(BlobDetector(), TilingConfig())  # than its room (its size + the edge margin)
    assert len(spread(far)) == 2 and spread.last_windows == 2
