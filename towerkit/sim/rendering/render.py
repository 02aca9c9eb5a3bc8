"""Rendered video of an approach: one MP4 per camera plus `truth.csv`, the exact projected boxes of every frame.

Frame k of every video shows trajectory sample k (the trajectory is sampled at the cameras' frame rate). Each frame
is the camera's precomputed sky/horizon/ground at the scene's time of day (sun from `towerkit.sim.rendering.sun`), the aircraft
mesh projected through the camera model and drawn anti-aliased with Lambertian shading, haze and lights
(`towerkit.sim.rendering.frame`), and seeded sensor noise. The truth boxes come from `towerkit.sim.observation.observe.observe_boxes`, so
rendered video and box-level datasets agree on every box.

truth.csv (one row per frame and camera; the `visible` and `true_*` columns follow boxes.csv):
    frame, t_s, camera_id, lat_deg, lon_deg, h_ell_m, along_m, cross_m, up_m, dtt_nm, visible (0|1),
    true_x_px, true_y_px, true_w_px, true_h_px

Example::

    from towerkit.sim.rendering.render import render_scenario
    result = render_scenario(trajectory, [cam1, cam2], aircraft_type("B738"), "12:00", "out/clip", max_seconds=10)
    print(result.videos, result.render_fps)
"""

from __future__ import annotations

import datetime as dt
import time
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.camera import CameraModel
from towerkit.errors import DataError
from towerkit.files import write_csv_atomic
from towerkit.sim.flight.aircraft import AircraftType
from towerkit.sim.rendering.frame import CameraBackground, FrameRenderer, Pose, prepare_background
from towerkit.sim.rendering.look import aircraft_look
from towerkit.sim.observation.observe import camera_poses, observe_boxes
from towerkit.sim.rendering.sky import lighting_for
from towerkit.sim.rendering.sun import DEFAULT_DATE, SunPosition, parse_time_of_day, sun_position, utc_offset_for
from towerkit.sim.flight.trajectory import Trajectory
from towerkit.sim.rendering.video import AtomicVideoWriter, video_format

CSV_FLOAT_FORMAT = "%.10g"  # truth.csv and clips.csv beside the videos: floats to 10 significant digits

TRUTH_COLUMNS = (
    "frame", "t_s", "camera_id", "lat_deg", "lon_deg", "h_ell_m", "along_m", "cross_m", "up_m", "dtt_nm", "visible",
    "true_x_px", "true_y_px", "true_w_px", "true_h_px",
)
Progress = Callable[[int, int], None]


class RenderConfig(BaseModel):
    """How scenes look and are stored. Defaults: the paper's clear weather (visibility 60 km, well over its
    "> 10 NM"), ~1.2 8-bit levels of sensor noise at daylight gain, 4x supersampling (8x for targets under 48 px),
    lights on, and "mp4v" video (see `towerkit.sim.rendering.video` for what each format keeps of faint targets)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    date: dt.date = DEFAULT_DATE
    utc_offset_h: Annotated[float, Field(ge=-12.0, le=14.0)] | None = None
    visibility_m: Annotated[float, Field(ge=1000.0, le=500_000.0)] = 60_000.0
    noise_sigma_levels: Annotated[float, Field(ge=0.0, le=30.0)] = 1.2
    supersample: Annotated[int, Field(ge=1, le=8)] = 4
    lights: bool = True
    video_format: Literal["mp4v", "mjpg", "ffv1"] = "mp4v"


@dataclass(frozen=True)
class RenderResult:
    """What `render_scenario` wrote and how fast. `render_s` is the time spent making frames (all cameras), without
    video encoding (`encode_s`)."""

    out_dir: Path
    videos: dict[str, Path]
    truth_csv: Path
    frames: int
    fps: float
    time_of_day: str
    sun: SunPosition
    render_s: float
    encode_s: float
    setup_s: float

    @property
    def render_fps(self) -> float:
        """Frames rendered per second per camera stream (the 1920x1080 target is >= 40)."""
        return self.frames * len(self.videos) / self.render_s if self.render_s > 0 else float("inf")


def scene_sun(camera: CameraModel, time_of_day: str | dt.time, config: RenderConfig = RenderConfig()) -> SunPosition:
    """The sun over a camera at local clock time `time_of_day` on `config.date` (UTC offset: the config's, else
    the airport's known zone, else the longitude's nominal zone)."""
    lat, lon = camera.origin[0], camera.origin[1]
    offset = config.utc_offset_h if config.utc_offset_h is not None else utc_offset_for(camera.camera.airport, lon)
    return sun_position(lat, lon, time_of_day, date=config.date, utc_offset_h=offset)


def _camera_seed(seed: int, camera_id: str, stream: int) -> np.random.Generator:
    """Independent, reproducible random streams per (seed, camera, purpose) without depending on camera order."""
    return np.random.default_rng([int(seed), zlib.crc32(camera_id.encode()), stream])


def camera_background(
    camera: CameraModel, time_of_day: str | dt.time, config: RenderConfig = RenderConfig()
) -> CameraBackground:
    """The static background of one camera at a time of day (~3 s at 1920x1080; reuse it across clips).

    The ground texture depends only on the camera id, so every clip of a camera shows the same ground.
    """
    sun = scene_sun(camera, time_of_day, config)
    lighting = lighting_for(sun.elevation_deg, sun.azimuth_deg)
    return prepare_background(
        camera, lighting, visibility_m=config.visibility_m, noise_sigma_levels=config.noise_sigma_levels,
        seed=zlib.crc32(camera.id.encode()),
    )


def frame_count(trajectory: Trajectory, fps: float, max_seconds: float | None) -> int:
    """How many frames to render: all samples, or the first `max_seconds`; DataError when the trajectory is not
    sampled at `fps` or nothing would be rendered."""
    n = len(trajectory)
    if n >= 2:
        step = float(np.median(np.diff(trajectory.t_s)))
        if abs(step * fps - 1.0) > 1e-6:
            raise DataError(
                f"trajectory is sampled every {step:.6f} s ({1.0 / step:.3f} Hz) but the cameras run at {fps:g} fps; "
                f"simulate it with ApproachConfig(fps={fps:g})"
            )
    if max_seconds is not None:
        n = min(n, int(np.floor(max_seconds * fps + 1e-9)))
    if n <= 0:
        raise DataError(f"nothing to render: trajectory has {len(trajectory)} samples, max_seconds={max_seconds}")
    return n


def _check_cameras(camera_models: Sequence[CameraModel]) -> float:
    if not camera_models:
        raise DataError("render_scenario needs at least one camera model")
    ids = [c.id for c in camera_models]
    if len(set(ids)) != len(ids):
        raise DataError(f"camera ids must be unique, got {ids}")
    rates = {float(c.camera.fps) for c in camera_models}
    if len(rates) != 1:
        raise DataError(f"cameras run at different frame rates {sorted(rates)}; render them in separate calls")
    return rates.pop()


@dataclass
class _Stream:
    """One camera's renderer, poses and truth boxes for a clip."""

    camera: CameraModel
    renderer: FrameRenderer
    centres: np.ndarray
    rotations: np.ndarray
    boxes: np.ndarray
    visible: np.ndarray
    rng: np.random.Generator = field(repr=False)

    def frame(self, k: int, overlay_truth: bool) -> np.ndarray:
        pose = Pose(self.centres[k], self.rotations[k])
        box = self.boxes[k] if overlay_truth and self.visible[k] else None
        return self.renderer.render(pose, self.rng, box)


def _streams(
    trajectory: Trajectory,
    camera_models: Sequence[CameraModel],
    aircraft: AircraftType,
    time_of_day: str | dt.time,
    frames: int,
    config: RenderConfig,
    seed: int,
    backgrounds: Mapping[str, CameraBackground] | None,
) -> list[_Stream]:
    look = aircraft_look(aircraft)
    clip = trajectory.slice(0, frames)
    streams = []
    for camera in camera_models:
        background = (backgrounds or {}).get(camera.id) or camera_background(camera, time_of_day, config)
        renderer = FrameRenderer(
            camera, look, background, visibility_m=config.visibility_m, supersample=config.supersample,
            lights=config.lights, noise_rng=_camera_seed(seed, camera.id, 1),
        )
        centres, rotations = camera_poses(clip, camera)
        boxes, visible = observe_boxes(clip, camera, aircraft)
        streams.append(
            _Stream(camera, renderer, centres, rotations, np.asarray(boxes, float), np.asarray(visible, bool),
                    _camera_seed(seed, camera.id, 2))
        )
    return streams


def render_frames(
    trajectory: Trajectory,
    camera: CameraModel,
    aircraft: AircraftType,
    time_of_day: str | dt.time,
    *,
    max_seconds: float | None = None,
    overlay_truth: bool = False,
    seed: int = 0,
    config: RenderConfig = RenderConfig(),
    background: CameraBackground | None = None,
) -> Iterator[np.ndarray]:
    """The BGR uint8 frames of one camera, one by one, without writing anything (previews, tests, detectors)."""
    frames = frame_count(trajectory, float(camera.camera.fps), max_seconds)
    backgrounds = {camera.id: background} if background is not None else None
    (stream,) = _streams(trajectory, [camera], aircraft, time_of_day, frames, config, seed, backgrounds)
    for k in range(frames):
        yield stream.frame(k, overlay_truth)


def truth_table(trajectory: Trajectory, streams_or_boxes: Sequence[tuple[str, np.ndarray, np.ndarray]], frames: int):
    """truth.csv as a pandas DataFrame: rows by frame, then camera (order of the cameras given)."""
    import pandas as pd

    tables = []
    for camera_id, boxes, visible in streams_or_boxes:
        boxes = np.asarray(boxes, float)[:frames]
        table = pd.DataFrame({
            "frame": np.arange(frames, dtype=np.int64),
            "t_s": trajectory.t_s[:frames],
            "camera_id": camera_id,
            "lat_deg": trajectory.lat_deg[:frames],
            "lon_deg": trajectory.lon_deg[:frames],
            "h_ell_m": trajectory.h_ell_m[:frames],
            "along_m": trajectory.along_m[:frames],
            "cross_m": trajectory.cross_m[:frames],
            "up_m": trajectory.up_m[:frames],
            "dtt_nm": trajectory.dtt_nm[:frames],
            "visible": np.asarray(visible, bool)[:frames].astype(np.int64),
            "true_x_px": boxes[:, 0],
            "true_y_px": boxes[:, 1],
            "true_w_px": boxes[:, 2],
            "true_h_px": boxes[:, 3],
        })
        table["order"] = len(tables)
        tables.append(table)
    table = pd.concat(tables, ignore_index=True).sort_values(["frame", "order"], kind="stable").drop(columns="order")
    return table.reset_index(drop=True)[list(TRUTH_COLUMNS)]


def render_scenario(
    trajectory: Trajectory,
    camera_models: Sequence[CameraModel],
    aircraft: AircraftType,
    time_of_day: str | dt.time,
    out_dir: str | Path,
    *,
    max_seconds: float | None = None,
    overlay_truth: bool = False,
    seed: int = 0,
    progress: Progress | None = None,
    config: RenderConfig = RenderConfig(),
    backgrounds: Mapping[str, CameraBackground] | None = None,
) -> RenderResult:
    """Render an approach for every camera into `out_dir/<camera_id>.mp4` (.avi / .mkv for the "mjpg" / "ffv1"
    video formats) and `out_dir/truth.csv`, all written atomically.

    `time_of_day` is local clock time 'HH:MM'; `seed` drives the sensor noise (same seed, same frames);
    `overlay_truth` draws the truth box into the video (for eyeballing only); `progress(done, total)` is called
    after each frame; `backgrounds` (camera id -> `camera_background(...)`) skips recomputing static backgrounds.
    """
    started = time.perf_counter()
    time_text = parse_time_of_day(time_of_day).strftime("%H:%M")
    fps = _check_cameras(camera_models)
    frames = frame_count(trajectory, fps, max_seconds)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    streams = _streams(trajectory, camera_models, aircraft, time_text, frames, config, seed, backgrounds)
    suffix = video_format(config.video_format).suffix
    sun = scene_sun(camera_models[0], time_text, config)
    writers = [
        AtomicVideoWriter(out / f"{s.camera.id}{suffix}", fps, s.camera.image_size_px, config.video_format)
        for s in streams
    ]
    setup_s = time.perf_counter() - started
    render_s = encode_s = 0.0
    try:
        for k in range(frames):
            for stream, writer in zip(streams, writers):
                t0 = time.perf_counter()
                image = stream.frame(k, overlay_truth)
                t1 = time.perf_counter()
                writer.write(image)
                render_s += t1 - t0
                encode_s += time.perf_counter() - t1
            if progress is not None:
                progress(k + 1, frames)
    except BaseException:
        for writer in writers:
            writer.abort()
        raise
    videos = {s.camera.id: w.close() for s, w in zip(streams, writers)}
    truth = truth_table(trajectory, [(s.camera.id, s.boxes, s.visible) for s in streams], frames)
    truth_path = write_csv_atomic(out / "truth.csv", truth, CSV_FLOAT_FORMAT)
    return RenderResult(
        out_dir=out, videos=videos, truth_csv=truth_path, frames=frames, fps=fps, time_of_day=time_text, sun=sun,
        render_s=render_s, encode_s=encode_s, setup_s=setup_s,
    )
