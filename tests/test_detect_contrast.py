"""The contrast detector and the horizon estimate on synthetic sky frames (towerkit.detect.synthetic).

Synthetic frames: sky gradient, textured ground below a horizon, Gaussian noise, head-on airliner silhouettes
drawn by 8x supersampling with their exact tight boxes. The measured accuracy on rendered clips is in the
benchmark (`python benchmarks/detector_bench.py`), not here.
"""

from __future__ import annotations

import numpy as np
import pytest

from towerkit.detect.backends.contrast import CONTINUATION_SCORE, ContrastSettings
from towerkit.detect.backends.horizon import estimate_horizon, horizon_rows
from towerkit.detect.registry import DetectorRegistry
from towerkit.detect.synthetic import SyntheticAircraft, sky_frame
from towerkit.errors import DetectorError


@pytest.fixture(scope="module")
def contrast():
    return DetectorRegistry().create("contrast")


def acquirable(dets):
    """The detections that may start a track (the sky's; blobs below the horizon only continue one)."""
    return dets.filter(dets.score >= CONTINUATION_SCORE)


def nearest(dets, xy):
    d = np.linalg.norm(dets.xywh[:, :2] - np.asarray(xy), axis=1)
    return int(np.argmin(d)), float(d.min())


@pytest.mark.parametrize("level", [140.0, 250.0], ids=["dark", "bright"])
def test_finds_small_aircraft_of_either_polarity_with_subpixel_centres(level):
    # the raw edges: the default size_offset_px adds the width the rendered aircraft's faded wing tips lose,
    # which these uniformly drawn silhouettes do not
    contrast = DetectorRegistry().create("contrast", size_offset_px=(0.0, 0.0))
    rng = np.random.default_rng(7)
    errors = []
    for seed in range(6):
        planes = [SyntheticAircraft(float(rng.uniform(100, 1800)), float(rng.uniform(80, 650)),
                                    float(rng.uniform(8, 40)), level) for _ in range(2)]
        frame, truth = sky_frame(aircraft=planes, seed=seed, noise_sigma=1.5)
        dets = acquirable(contrast(frame))
        assert len(dets) == 2, (seed, dets.xywh)
        for box in truth:
            i, err = nearest(dets, box[:2])
            errors.append(err)
            assert dets.class_id[i] == 4 and 0.5 < dets.score[i] < 1.0
            assert abs(dets.xywh[i, 2] - box[2]) < 0.35 * box[2] + 2.0  # width within a third (+2 px)
    assert np.median(errors) < 0.5 and max(errors) < 1.5, errors


def test_no_false_alarms_on_empty_noisy_frames_and_ground_texture_is_ignored(contrast):
    found, below = 0, 0
    sky_only = DetectorRegistry().create("contrast", below_horizon_px=0)
    for seed, sigma in enumerate([0.5, 1.0, 2.0, 4.0, 8.0]):
        frame, _ = sky_frame(seed=seed, noise_sigma=sigma)  # textured ground below row 760
        dets = contrast(frame)
        found += len(acquirable(dets)) + len(sky_only(frame))
        # ground texture in the band below the horizon may be reported, but only as a track's continuation
        assert (dets.xywh[dets.score < CONTINUATION_SCORE, 1] > 760).all()
        assert (dets.xywh[:, 1] <= 760 + ContrastSettings().below_horizon_px).all()
        below += int((dets.score < CONTINUATION_SCORE).sum())
    assert found == 0
    assert below > 0  # this texture is clutter: what the score keeps from ever starting a track
    # without the horizon mask the same ground texture is full of "targets" that could start one
    unmasked = DetectorRegistry().create("contrast", horizon="none")
    frame, _ = sky_frame(seed=1, noise_sigma=2.0)
    assert (acquirable(unmasked(frame)).xywh[:, 1] > 760).sum() > 0


def test_works_the_same_on_a_640_tile(contrast):
    frame, truth = sky_frame(aircraft=[SyntheticAircraft(1000.3, 900.6, 20.0, 150.0)], height_px=1280,
                             horizon_row=None, seed=4)
    whole = contrast(frame)
    tile = contrast(np.ascontiguousarray(frame[640:1280, 640:1280])).shifted(640, 640)
    assert len(whole) == len(tile) == 1
    np.testing.assert_allclose(tile.xywh, whole.xywh, atol=0.05)
    assert nearest(tile, truth[0, :2])[1] < 0.5


def test_frame_is_not_modified_and_garbage_is_rejected(contrast):
    frame, _ = sky_frame(aircraft=[SyntheticAircraft(500, 300, 12)], seed=2)
    before = frame.copy()
    contrast(frame)
    np.testing.assert_array_equal(frame, before)
    with pytest.raises(DetectorError, match="H x W x 3 uint8"):
        contrast(frame.astype(np.float32))
    with pytest.raises(DetectorError, match="rejected settings"):
        DetectorRegistry().create("contrast", k_sigma=-1)
    with pytest.raises(ValueError):
        ContrastSettings(polarity="sideways")


@pytest.mark.parametrize("slope", [0.0, 0.02, -0.03])
def test_horizon_line_is_found_with_roll(slope):
    import cv2

    frame, _ = sky_frame(seed=3, noise_sigma=2.0)
    gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    # tilt the image about its centre: the horizon row becomes 760 + slope * (x - 960) (small-angle shear)
    shear = np.float32([[1, 0, 0], [slope, 1, -slope * 960]])
    tilted = cv2.warpAffine(gray, shear, (1920, 1080), borderMode=cv2.BORDER_REPLICATE)
    intercept, found_slope = estimate_horizon(tilted)
    assert abs(found_slope - slope) < 0.002
    assert abs(intercept + found_slope * 960 - 760) < 2.0


def test_no_horizon_in_an_all_sky_image_and_padding_rows_are_ignored():
    import cv2

    sky, _ = sky_frame(horizon_row=None, seed=5)
    gray = cv2.cvtColor(sky, cv2.COLOR_BGR2GRAY)
    assert estimate_horizon(gray) is None
    padded = np.zeros((1280, 1920), np.uint8)
    padded[:1080] = gray  # tiling's black padding below an all-sky frame: not a horizon
    assert estimate_horizon(padded) is None
    assert (horizon_rows(None, 1920, 64, 1080) == 1080).all()


def test_sky_rows_follow_the_line_band_by_band():
    rows = horizon_rows((500.0, 0.1), 256, 64, 1080)
    np.testing.assert_array_equal(rows, [500, 506, 512, 519])  # the higher end of the line in each band



def _wing_frame(seed: int, faint: float = -3.0, sigma: float = 1.0) -> np.ndarray:
    """Grey sky (200) with a head-on airliner reduced to lines: a clear 10 x 2 px body and 1-px wings of 10 px on
    each side, `faint` grey levels (below the detection threshold on their own). True extent: columns 290..319."""
    rng = np.random.default_rng(seed)
    gray = np.full((400, 640), 200.0) + rng.normal(0, sigma, (400, 640))
    gray[200:202, 300:310] -= 12.0
    gray[201, 290:300] += faint
    gray[201, 310:320] += faint
    return np.repeat(np.clip(np.round(gray), 0, 255).astype(np.uint8)[..., None], 3, axis=2)


def test_growth_brings_in_faint_wing_tips(contrast):
    # the body alone is ~10-17 px wide; hysteresis growth follows the faint wings out to the 30-px span
    no_growth = DetectorRegistry().create("contrast", grow_k_sigma=1000.0)
    grown = [contrast(_wing_frame(seed)).xywh for seed in range(8)]
    plain = [no_growth(_wing_frame(seed)).xywh for seed in range(8)]
    assert all(len(b) == 1 for b in grown + plain)
    assert abs(np.median([b[0, 2] for b in grown]) - 30.0) < 3.0
    assert np.median([b[0, 2] for b in plain]) < 25.0
    # growth moves the side edges only: centres stay on the body's
    assert max(abs(b[0, 1] - 201.0) for b in grown) < 1.0


def _lights_frame(sky: float, seed: int = 3) -> np.ndarray:
    """Dark (dawn) or bright sky with two pairs of saturated 2 x 2 landing lights centred on (400, 300)."""
    rng = np.random.default_rng(seed)
    gray = np.full((600, 800), sky) + rng.normal(0, 2.0, (600, 800))
    for x in (392, 396, 403, 407):
        gray[300:302, x:x + 2] = 250.0
    return np.repeat(np.clip(np.round(gray), 0, 255).astype(np.uint8)[..., None], 3, axis=2)


def test_lights_alone_give_the_aircraft_box_above_them():
    # the lights' own box (the span rule off, it is tested below): the lift is a part of that box's width
    lifted = DetectorRegistry().create("contrast", lights_span_ratio=0.0)
    unlifted = DetectorRegistry().create("contrast", lights_lift=0.0, lights_span_ratio=0.0)
    dawn = lifted(_lights_frame(60.0))
    plain = unlifted(_lights_frame(60.0))
    assert len(dawn) == len(plain) == 1
    assert abs(plain.xywh[0, 1] - 300.5) < 0.3  # the lights' own centre
    lift = 0.1 * (dawn.xywh[0, 2] - ContrastSettings().size_offset_px[0])  # x the width before the offset
    np.testing.assert_allclose(dawn.xywh[0, 1], plain.xywh[0, 1] - lift, atol=1e-6)
    # a bright blob against a bright (day) sky is sunlit skin, not lights: no lift
    day, day_plain = lifted(_lights_frame(200.0)), unlifted(_lights_frame(200.0))
    np.testing.assert_allclose(day.xywh, day_plain.xywh)


def _light_pair_frame(sky: float, separation_px: int, seed: int = 4) -> np.ndarray:
    """Two saturated 2 x 2 landing lights `separation_px` apart (centre to centre) around x = 400.5, row 300.5."""
    rng = np.random.default_rng(seed)
    gray = np.full((600, 800), sky) + rng.normal(0, 2.0, (600, 800))
    for x in (400 - separation_px // 2, 400 + separation_px - separation_px // 2):
        gray[300:302, x:x + 2] = 250.0
    return np.repeat(np.clip(np.round(gray), 0, 255).astype(np.uint8)[..., None], 3, axis=2)


@pytest.mark.parametrize("separation", [4, 6, 9])
def test_resolved_landing_lights_give_the_span(contrast, separation):
    # wing-root lights lights_span_ratio x the span apart: the box spans the (unseen) wings, centred on the pair
    ratio = ContrastSettings().lights_span_ratio
    (box,) = contrast(_light_pair_frame(60.0, separation)).xywh
    centre = 400.5 + (separation % 2) / 2
    assert abs(box[2] - separation / ratio) < 0.5 and abs(box[0] - centre) < 0.3, box
    # off (ratio 0), the box is the lights' own; one light alone has no pair to measure
    off = DetectorRegistry().create("contrast", lights_span_ratio=0.0)
    assert off(_light_pair_frame(60.0, separation)).xywh[0, 2] < separation / ratio - 5
    assert contrast(_light_pair_frame(60.0, 0)).xywh[0, 2] < 8  # both at one place: a single light


def test_contrast_asks_for_tiles_and_a_running_mean(contrast):
    assert contrast.info.wants_tiling and contrast.info.temporal_frames == 6
    assert DetectorRegistry().create("contrast", temporal_frames=1).info.temporal_frames == 1


def _horizon_frame(aircraft_row: float | None, seed: int = 5, width: int = 40, sky: float = 170.0,
                   ground: float = 70.0, horizon: int = 500) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Sky with a gradient above row `horizon`, flat dark ground below it (the renderer's, and a sea's), noise 1.5;
    a dark head-on airliner drawn as wings `width` px x 3 px, a body 6 x 8 px and a fin 2 x 5 px, its box centred on
    (700, aircraft_row) (None: no aircraft). Returns the BGR frame and the aircraft's true box."""
    rng = np.random.default_rng(seed)
    rows = np.arange(1080, dtype=np.float64)[:, None]
    gray = np.where(rows < horizon, sky - 20.0 * (horizon - rows) / horizon, ground) + np.zeros((1080, 1920))
    box = (700.0, float(aircraft_row or 0.0), float(width), 13.0)
    if aircraft_row is not None:
        top = int(round(aircraft_row - 6.5))
        gray[top:top + 5, 699:701] = 35.0  # fin
        gray[top + 5:top + 13, 697:703] = 35.0  # body
        gray[top + 7:top + 10, 700 - width // 2:700 + width // 2] = 35.0  # wings
        box = (699.5 + 0.5, top + 6.0, float(width), 13.0)
    gray += rng.normal(0.0, 1.5, gray.shape)
    image = np.clip(np.round(gray), 0, 255).astype(np.uint8)
    return np.repeat(image[..., None], 3, axis=2), box


def test_no_false_alarm_on_a_flat_horizon():
    # the flattening removes the sky -> ground step itself: a sharp horizon is not a target
    contrast = DetectorRegistry().create("contrast")
    for seed in range(3):
        frame, _ = _horizon_frame(None, seed=seed)
        assert len(contrast(frame)) == 0


@pytest.mark.parametrize("row", [480.0, 500.0, 530.0], ids=["above", "on", "below"])
def test_an_aircraft_at_or_below_the_horizon_is_found(row):
    # near the threshold an aircraft is lower than the tower's camera: it crosses the horizon and is then seen
    # against the ground; the sky-only mask (below_horizon_px = 0) loses it there
    contrast = DetectorRegistry().create("contrast", size_offset_px=(0.0, 0.0))
    frame, (x, y, w, h) = _horizon_frame(row)
    dets = contrast(frame)
    assert len(dets) == 1, dets.xywh
    bx, by, bw, bh = dets.xywh[0]
    assert abs(bx - x) < 1.0 and abs(by - y) < 2.0 and abs(bw - w) < 0.15 * w, (dets.xywh, (x, y, w, h))
    # wholly in the sky the sky-only mask reads, it may start a track; reaching the horizon or below, only continue
    sky_only_reads = y + h / 2 <= 500 - ContrastSettings().horizon_margin_px
    assert (dets.score[0] >= CONTINUATION_SCORE) == sky_only_reads
    sky_only = DetectorRegistry().create("contrast", below_horizon_px=0)
    if row >= 500:
        assert len(sky_only(frame)) == 0


def test_the_stage_follows_an_aircraft_onto_the_ground_but_never_acquires_there():
    from towerkit.detect.spec import DetectorSpec
    from towerkit.detect.stage import DetectionStage

    spec = DetectorSpec(backend="contrast", mode="roi", temporal_frames=1)
    stage = DetectionStage(DetectorRegistry().create("contrast"), spec)
    assert stage.selector.acquire_min_score == CONTINUATION_SCORE
    for k, row in enumerate(np.arange(470.0, 541.0, 5.0)):  # descending through the horizon at row 500
        result = stage(_horizon_frame(float(row), seed=k)[0])
        assert result.chosen is not None, row
        assert abs(result.chosen_xywh[1] - row) < 2.5
    fresh = DetectionStage(DetectorRegistry().create("contrast"), spec)
    result = fresh(_horizon_frame(530.0)[0])
    assert len(result.detections) == 0 and result.chosen is None  # a ground blob starts no track: not even reported


def test_ground_clutter_continues_a_track_only_inside_the_plain_gate():
    from towerkit.detect.roi import BoxSelector

    selector = BoxSelector(gate_px=60.0, acquire_min_score=CONTINUATION_SCORE)
    assert selector.choose(np.array([[500.0, 400.0, 20.0, 6.0]]), np.array([0.9])) == 0
    for _ in range(3):
        assert selector.choose(np.zeros((0, 4)), np.zeros(0)) is None  # missed 3 times: the gate is 4 x 60 px
    clutter = np.array([[650.0, 420.0, 10.0, 4.0]])  # 150 px away, scored as ground
    assert selector.choose(clutter, np.array([0.4])) is None
    assert selector.choose(clutter, np.array([0.9])) == 0  # the same box from the sky would continue it
