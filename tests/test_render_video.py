"""Rendered video end to end on a small camera: MP4s read back with the right frame count and size, truth.csv equals
observe_boxes, the drawn aircraft sits inside its truth box, seeds reproduce, writes are atomic, errors are clear."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from towerkit.camera import CameraModel
from towerkit.descriptors import Camera
from towerkit.errors import DataError
from towerkit.sim.flight.aircraft import aircraft_type
from towerkit.sim.observation.observe import observe_boxes
from towerkit.sim.rendering.render import TRUTH_COLUMNS, RenderConfig, camera_background, render_frames, render_scenario
from towerkit.sim.flight.trajectory import ApproachConfig, simulate_approach
from towerkit.sim.rendering.video import AtomicVideoWriter, probe_video

QUIET = RenderConfig(noise_sigma_levels=0.0)


def reduced(camera: Camera, camera_id: str, width_px: int = 320, height_px: int = 180, fx_px: float = 1500.0) -> Camera:
    """The descriptor's pose with a small sensor (a narrower lens than the real one keeps the aircraft a few px wide)."""
    intrinsics = {"width_px": width_px, "height_px": height_px, "fx_px": fx_px, "fy_px": fx_px}
    return Camera.model_validate({**camera.model_dump(), "id": camera_id, "intrinsics": intrinsics})


@pytest.fixture(scope="module")
def b738():
    return aircraft_type("B738")


@pytest.fixture(scope="module")
def cameras(registry, wsss):
    return [
        CameraModel.from_descriptor(reduced(registry.camera(cid), f"small-{cid}"), wsss)
        for cid in ("wsss-cam1", "wsss-cam2")
    ]


@pytest.fixture(scope="module")
def approach(wsss):
    """The last part of a seeded approach, from 2.5 NM: a target ~10-20 px wide on the small cameras."""
    trajectory = simulate_approach(wsss, "02L", ApproachConfig(), np.random.default_rng(3))
    start = int(np.nonzero(trajectory.dtt_nm <= 2.5)[0][0])
    return trajectory.slice(start)


def test_half_second_clip_reads_back_with_truth(tmp_path, cameras, approach, b738):
    result = render_scenario(approach, cameras, b738, "12:00", tmp_path / "clip", max_seconds=0.5, seed=4)
    assert result.frames == 15 and result.fps == 30.0
    assert sorted(p.name for p in (tmp_path / "clip").iterdir()) == ["small-wsss-cam1.mp4", "small-wsss-cam2.mp4", "truth.csv"]
    for camera in cameras:
        info = probe_video(result.videos[camera.id])
        assert (info.frames, info.width_px, info.height_px) == (15, 320, 180)
        assert info.fps == pytest.approx(30.0)
    truth = pd.read_csv(result.truth_csv)
    assert list(truth.columns) == list(TRUTH_COLUMNS)
    assert len(truth) == 30 and truth["frame"].tolist() == [k for k in range(15) for _ in range(2)]
    for camera in cameras:
        rows = truth[truth["camera_id"] == camera.id]
        boxes, visible = observe_boxes(approach.slice(0, 15), camera, b738)
        assert rows[["true_x_px", "true_y_px", "true_w_px", "true_h_px"]].to_numpy() == pytest.approx(boxes, abs=1e-6)
        assert rows["visible"].tolist() == visible.astype(int).tolist() and visible.all()
        assert rows["lat_deg"].to_numpy() == pytest.approx(approach.lat_deg[:15], abs=1e-9)
        assert rows["dtt_nm"].to_numpy() == pytest.approx(approach.dtt_nm[:15], abs=1e-9)
    assert result.render_fps > 0 and result.sun.elevation_deg > 60.0


def test_drawn_aircraft_fills_its_truth_box(cameras, approach, b738):
    """Without noise, every changed pixel is inside the truth box (+1 px of anti-aliasing) and the drawn silhouette
    reaches the box on all four sides: the video and box-level truth agree."""
    camera = cameras[0]
    clip = approach.slice(0, 3)
    background = camera_background(camera, "12:00", QUIET)
    frames = list(render_frames(clip, camera, b738, "12:00", config=QUIET.model_copy(update={"lights": False}), background=background))
    boxes, _ = observe_boxes(clip, camera, b738)
    for frame, (x, y, w, h) in zip(frames, boxes):
        changed = np.any(frame != background.image_bgr, axis=2)
        rows, cols = np.nonzero(changed)
        assert rows.size > 10
        assert cols.min() >= np.floor(x - w / 2) - 1 and cols.max() <= np.ceil(x + w / 2) + 1
        assert rows.min() >= np.floor(y - h / 2) - 1 and rows.max() <= np.ceil(y + h / 2) + 1
        assert cols.min() <= x - w / 2 + 1.5 and cols.max() >= x + w / 2 - 1.5  # wing tip to wing tip
        assert rows.min() <= y - h / 2 + 1.5 and rows.max() >= y + h / 2 - 1.5  # fin top to wheels
        # Not a rectangle: the silhouette covers well under half of its box.
        assert changed[rows.min() : rows.max() + 1, cols.min() : cols.max() + 1].mean() < 0.6


def test_same_seed_same_frames_and_noise_changes_with_the_seed(cameras, approach, b738):
    camera = cameras[1]
    clip = approach.slice(0, 4)
    background = camera_background(camera, "17:00")
    first = list(render_frames(clip, camera, b738, "17:00", seed=11, background=background))
    again = list(render_frames(clip, camera, b738, "17:00", seed=11, background=background))
    other = list(render_frames(clip, camera, b738, "17:00", seed=12, background=background))
    assert all(np.array_equal(a, b) for a, b in zip(first, again))
    assert not np.array_equal(first[0], other[0])
    assert not np.array_equal(first[0], first[1])  # fresh noise every frame
    noise = first[0].astype(float) - background.image_bgr
    assert 0.5 < noise[:40].std() < 3.0  # a little sensor noise, as configured (1.2 levels at daylight gain)


def test_overlay_draws_the_truth_box(cameras, approach, b738):
    camera = cameras[0]
    clip = approach.slice(0, 1)
    (plain,) = render_frames(clip, camera, b738, "12:00", config=QUIET)
    (boxed,) = render_frames(clip, camera, b738, "12:00", config=QUIET, overlay_truth=True)
    green = (boxed[..., 1] == 255) & (boxed[..., 0] == 0) & (boxed[..., 2] == 0)
    (x, y, w, h), = observe_boxes(clip, camera, b738)[0]
    rows, cols = np.nonzero(green)
    assert green.sum() > 2 * (w + h) and not ((plain[..., 1] == 255) & (plain[..., 0] == 0)).any()
    assert cols.min() == pytest.approx(x - w / 2 - 1, abs=1.5) and cols.max() == pytest.approx(x + w / 2 + 1, abs=1.5)


def test_mjpg_format_and_atomic_writes(tmp_path, cameras, approach, b738):
    out = tmp_path / "mjpg"
    result = render_scenario(approach, cameras[:1], b738, "06:00", out, max_seconds=0.2, config=RenderConfig(video_format="mjpg"))
    assert result.videos[cameras[0].id].suffix == ".avi"
    assert probe_video(result.videos[cameras[0].id]).frames == 6
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_an_interrupted_render_leaves_no_video(tmp_path, cameras, approach, b738):
    out = tmp_path / "broken"

    def stop(done: int, total: int) -> None:
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        render_scenario(approach, cameras, b738, "12:00", out, max_seconds=0.5, progress=stop)
    assert list(out.iterdir()) == []


def test_writer_rejects_wrong_frames_and_names(tmp_path):
    with pytest.raises(DataError, match=r"\*\.mp4"):
        AtomicVideoWriter(tmp_path / "clip.avi", 30.0, (64, 48), "mp4v")
    with pytest.raises(DataError, match="unknown video format"):
        AtomicVideoWriter(tmp_path / "clip.mp4", 30.0, (64, 48), "h265")
    with AtomicVideoWriter(tmp_path / "clip.mp4", 30.0, (64, 48)) as writer:
        with pytest.raises(DataError, match="64x48 uint8 BGR"):
            writer.write(np.zeros((48, 60, 3), np.uint8))
        writer.write(np.zeros((48, 64, 3), np.uint8))
    assert probe_video(tmp_path / "clip.mp4").frames == 1
    with pytest.raises(DataError, match="cannot open"):
        probe_video(tmp_path / "missing.mp4")


def test_clear_errors_for_bad_inputs(tmp_path, cameras, approach, b738):
    with pytest.raises(DataError, match="at least one camera"):
        render_scenario(approach, [], b738, "12:00", tmp_path)
    with pytest.raises(DataError, match="ApproachConfig\\(fps=30\\)"):
        render_scenario(approach.slice(0, 40, 2), cameras, b738, "12:00", tmp_path)
    with pytest.raises(DataError, match="unique"):
        render_scenario(approach, [cameras[0], cameras[0]], b738, "12:00", tmp_path)
    with pytest.raises(DataError, match="nothing to render"):
        render_scenario(approach, cameras, b738, "12:00", tmp_path, max_seconds=0.01)
    with pytest.raises(DataError, match="HH:MM"):
        render_scenario(approach, cameras, b738, "noon", tmp_path)
    with pytest.raises(ValueError):
        RenderConfig(visibility_m=10.0)
    assert list(tmp_path.iterdir()) == []
