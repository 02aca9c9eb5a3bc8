"""Short rendered clips for detector benchmarks: for each time of day, one randomised approach and a few seconds of
video starting at each of several distances (default 10, 8, 6, 4 and 2 NM to touchdown), so a detector is tried
from the faintest 9 px target at 10 NM to a large silhouette at 2 NM without rendering four-minute approaches.

Layout under `out_dir`::

    clips.csv                          one row per clip (the index below)
    <HHMM>/<NN>nm/<camera_id>.<ext>    the videos (ext by video format: .avi for the default "mjpg")
    <HHMM>/<NN>nm/truth.csv            per frame and camera: exact projected boxes (towerkit.sim.rendering.render)

clips.csv: time_of_day, segment_nm, directory (relative to out_dir), frames, start_dtt_nm, end_dtt_nm,
sun_elevation_deg, sun_azimuth_deg, video_format, scenario_seed, noise_seed.

The default video format is "mjpg" (intra-only, keeps ~85 % of a 10 NM target's contrast); "mp4v" plays
everywhere but its fixed quantiser erases most of that contrast (`towerkit.sim.rendering.video`).
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from towerkit.camera import CameraModel
from towerkit.descriptors.models import Airport, Camera
from towerkit.errors import DataError
from towerkit.files import write_csv_atomic
from towerkit.sim.flight.aircraft import aircraft_type
from towerkit.sim.rendering.render import (
    CSV_FLOAT_FORMAT,
    Progress,
    RenderConfig,
    RenderResult,
    camera_background,
    render_scenario,
)
from towerkit.sim.rendering.sun import parse_time_of_day
from towerkit.sim.flight.trajectory import ApproachConfig, Trajectory, simulate_approach

DEFAULT_SEGMENTS_NM = (10.0, 8.0, 6.0, 4.0, 2.0)
BENCHMARK_RENDER = RenderConfig(video_format="mjpg")


@dataclass(frozen=True)
class Clip:
    """One rendered benchmark clip."""

    time_of_day: str
    segment_nm: float
    directory: Path
    start_dtt_nm: float
    end_dtt_nm: float
    scenario_seed: int
    noise_seed: int
    result: RenderResult


def segment_start_indices(dtt_nm: np.ndarray, segments_nm: Sequence[float]) -> list[int]:
    """For each segment distance, the first sample at or inside it (dtt <= distance); DataError if the approach
    never gets there or starts inside it by more than 0.05 NM (the clip would not begin at that distance)."""
    dtt = np.asarray(dtt_nm, dtype=np.float64)
    starts = []
    for distance in segments_nm:
        inside = np.nonzero(dtt <= distance + 1e-9)[0]
        if inside.size == 0:
            raise DataError(f"the approach never comes within {distance} NM of touchdown (closest {dtt.min():.2f} NM)")
        if inside[0] == 0 and dtt[0] < distance - 0.05:
            raise DataError(f"the approach starts at {dtt[0]:.2f} NM, inside the {distance} NM segment; start farther out")
        starts.append(int(inside[0]))
    return starts


def _models(airport: Airport, cameras: Sequence[CameraModel | Camera]) -> list[CameraModel]:
    return [c if isinstance(c, CameraModel) else CameraModel.from_descriptor(c, airport) for c in cameras]


def _seed(*parts: int) -> int:
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1)[0])


def render_benchmark_clips(
    airport: Airport,
    runway: str,
    cameras: Sequence[CameraModel | Camera],
    times_of_day: Sequence[str | dt.time],
    seconds: float,
    out_dir: str | Path,
    seed: int = 0,
    *,
    aircraft: str = "B738",
    segments_nm: Sequence[float] = DEFAULT_SEGMENTS_NM,
    config: RenderConfig = BENCHMARK_RENDER,
    approach: ApproachConfig | None = None,
    progress: Progress | None = None,
) -> list[Clip]:
    """Render `seconds` of video from each segment distance, for each time of day (see the module docstring).

    One approach per time of day (randomised by `seed` and the time's position in the list, the same for every
    segment); backgrounds are computed once per camera and time. Returns the clips; writes `out_dir/clips.csv`.
    """
    if seconds <= 0:
        raise DataError(f"seconds must be positive (got {seconds})")
    models = _models(airport, cameras)
    if not models:
        raise DataError("render_benchmark_clips needs at least one camera")
    fps = float(models[0].camera.fps)
    base = approach or ApproachConfig()
    flight = base.model_copy(update={"aircraft": aircraft, "fps": fps, "start_dtt_nm": float(max(segments_nm))})
    flight = ApproachConfig.model_validate(flight.model_dump())
    kind = aircraft_type(aircraft)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    per_clip = int(np.floor(seconds * fps + 1e-9))
    total = per_clip * len(segments_nm) * len(times_of_day)
    done = 0
    clips: list[Clip] = []
    for t_index, time_of_day in enumerate(times_of_day):
        time_text = parse_time_of_day(time_of_day).strftime("%H:%M")
        scenario_seed = _seed(seed, t_index)
        trajectory: Trajectory = simulate_approach(airport, runway, flight, np.random.default_rng(scenario_seed))
        backgrounds = {m.id: camera_background(m, time_text, config) for m in models}
        for s_index, (segment, start) in enumerate(zip(segments_nm, segment_start_indices(trajectory.dtt_nm, segments_nm))):
            piece = trajectory.slice(start, start + per_clip)
            directory = out / time_text.replace(":", "") / f"{segment:02.0f}nm"
            noise_seed = _seed(seed, t_index, s_index, 1)

            def step(k: int, n: int, offset: int = done) -> None:
                if progress is not None:
                    progress(offset + k, total)

            result = render_scenario(
                piece, models, kind, time_text, directory, seed=noise_seed, progress=step, config=config,
                backgrounds=backgrounds,
            )
            done += per_clip
            clips.append(Clip(
                time_text, float(segment), directory, float(piece.dtt_nm[0]), float(piece.dtt_nm[result.frames - 1]),
                scenario_seed, noise_seed, result,
            ))
    write_csv_atomic(out / "clips.csv", clip_index(clips, out, config.video_format), CSV_FLOAT_FORMAT)
    return clips


def clip_index(clips: Sequence[Clip], root: Path, video_format: str):
    """clips.csv as a DataFrame (directories relative to `root`)."""
    import pandas as pd

    return pd.DataFrame([
        {
            "time_of_day": c.time_of_day,
            "segment_nm": c.segment_nm,
            "directory": c.directory.relative_to(root).as_posix(),
            "frames": c.result.frames,
            "start_dtt_nm": c.start_dtt_nm,
            "end_dtt_nm": c.end_dtt_nm,
            "sun_elevation_deg": c.result.sun.elevation_deg,
            "sun_azimuth_deg": c.result.sun.azimuth_deg,
            "video_format": video_format,
            "scenario_seed": c.scenario_seed,
            "noise_seed": c.noise_seed,
        }
        for c in clips
    ])
