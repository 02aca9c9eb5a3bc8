"""`towerkit render ...`: rendered video of approaches (clip), detector benchmark clips, documentation previews."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from towerkit.cli.options import root_option

app = typer.Typer(no_args_is_help=True, help="Rendered camera video of simulated approaches (towerkit.sim.rendering.render).")
console = Console()

FORMATS = "mp4v (.mp4, plays anywhere), mjpg (.avi, keeps faint targets), ffv1 (.mkv, lossless, slow)"


def _registry(root: Path | None):  # type: ignore[no-untyped-def]
    from towerkit.descriptors import Registry

    return Registry.discover(root)


def _setup(registry, airport: str, runway: str, camera_ids: list[str] | None):  # type: ignore[no-untyped-def]
    """The airport and camera models to render (every camera watching the runway unless ids are given)."""
    from towerkit.camera import CameraModel
    from towerkit.errors import DataError

    airport_descriptor = registry.airport(airport)
    airport_descriptor.runway(runway)
    cameras = [registry.camera(c) for c in camera_ids] if camera_ids else registry.cameras_at(airport, runway)
    if not cameras:
        raise DataError(f"no camera watches {airport} {runway} (add cameras/{airport}/<id>.yaml with runway: {runway})")
    return airport_descriptor, [CameraModel.from_descriptor(c, airport_descriptor) for c in cameras]


def _config(video_format: str, *times: str):  # type: ignore[no-untyped-def]
    """Check the cheap arguments before any work: the video format and the times of day."""
    from towerkit.sim.rendering.render import RenderConfig
    from towerkit.sim.rendering.sun import parse_time_of_day
    from towerkit.sim.rendering.video import video_format as check_format

    check_format(video_format)
    for value in times:
        parse_time_of_day(value)
    return RenderConfig.model_validate({"video_format": video_format})


def _bar(description: str):  # type: ignore[no-untyped-def]
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    columns = (TextColumn(description), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn())
    return Progress(*columns, console=console, transient=True)


@app.command("clip")
def clip(
    out: Path = typer.Option(..., help="Directory for <camera_id>.mp4 (per camera) and truth.csv"),
    time: str = typer.Option("12:00", "--time", help="Local clock time HH:MM (the paper: 06:00 08:00 12:00 17:00 18:00)"),
    seconds: float = typer.Option(10.0, min=0.0, help="Seconds of video from the start (0: the whole approach)"),
    start_nm: float = typer.Option(10.0, min=0.6, max=30.0, help="Distance to touchdown where the approach starts"),
    airport: str = typer.Option("WSSS", help="Airport ICAO code"),
    runway: str = typer.Option("02L", help="Landing runway end"),
    camera: list[str] = typer.Option(None, help="Camera id (repeatable; default: every camera watching the runway)"),
    aircraft: str = typer.Option("B738", help="Aircraft type code"),
    seed: int = typer.Option(0, min=0, help="Seed of the approach and the sensor noise"),
    video_format: str = typer.Option("mp4v", "--format", help=FORMATS),
    overlay: bool = typer.Option(False, help="Draw the truth box into the video"),
    root: Path = root_option(),
) -> None:
    """Fly one seeded approach and render it from every camera; prints files, sizes and the render speed."""
    import numpy as np

    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.sim.rendering.render import render_scenario
    from towerkit.sim.flight.trajectory import ApproachConfig, simulate_approach

    config = _config(video_format, time)
    airport_descriptor, models = _setup(_registry(root), airport, runway, camera)
    kind = aircraft_type(aircraft)
    flight = ApproachConfig(aircraft=kind.code, fps=models[0].camera.fps, start_dtt_nm=start_nm)
    trajectory = simulate_approach(airport_descriptor, runway, flight, np.random.default_rng(seed))
    with _bar(f"rendering {airport} {runway} at {time}") as bar:
        task = bar.add_task("render", total=None)
        result = render_scenario(
            trajectory, models, kind, time, out, max_seconds=seconds or None, overlay_truth=overlay, seed=seed,
            config=config, progress=lambda done, total: bar.update(task, completed=done, total=total),
        )
    for camera_id, path in result.videos.items():
        console.print(f"{path}  {path.stat().st_size / 1e6:.1f} MB", soft_wrap=True)
    console.print(
        f"{result.frames} frames x {len(result.videos)} cameras, sun {result.sun.elevation_deg:+.1f} deg: rendering "
        f"{result.render_fps:.0f} frames/s (without encoding; encoding took {result.encode_s:.1f} s), truth in "
        f"{result.truth_csv}",
        soft_wrap=True,
    )


@app.command("benchmark")
def benchmark(
    out: Path = typer.Option(..., help="Directory for clips.csv and <HHMM>/<NN>nm/ clips"),
    times: str = typer.Option("06:00,08:00,12:00,17:00,18:00", help="Comma-separated local times HH:MM"),
    seconds: float = typer.Option(2.0, min=0.04, help="Seconds of video per segment"),
    segments: str = typer.Option("10,8,6,4,2", help="Comma-separated distances to touchdown (NM) where clips start"),
    airport: str = typer.Option("WSSS", help="Airport ICAO code"),
    runway: str = typer.Option("02L", help="Landing runway end"),
    camera: list[str] = typer.Option(None, help="Camera id (repeatable; default: every camera watching the runway)"),
    aircraft: str = typer.Option("B738", help="Aircraft type code"),
    seed: int = typer.Option(0, min=0, help="Master seed (approaches and noise)"),
    video_format: str = typer.Option("mjpg", "--format", help=FORMATS),
    root: Path = root_option(),
) -> None:
    """Short clips from 10 NM to 2 NM for each time of day, for tuning and scoring detectors."""
    from towerkit.errors import DataError
    from towerkit.sim.rendering.clips import render_benchmark_clips

    time_list = [t.strip() for t in times.split(",") if t.strip()]
    config = _config(video_format, *time_list)
    try:
        distances = [float(s) for s in segments.split(",") if s.strip()]
    except ValueError:
        raise DataError(f"--segments must be comma-separated numbers of NM, e.g. 10,8,6,4,2 (got {segments!r})") from None
    if not distances or not time_list:
        raise DataError("give at least one --times value and one --segments distance")
    airport_descriptor, models = _setup(_registry(root), airport, runway, camera)
    with _bar("rendering benchmark clips") as bar:
        task = bar.add_task("clips", total=None)
        clips = render_benchmark_clips(
            airport_descriptor, runway, models, time_list, seconds, out, seed,
            aircraft=aircraft, segments_nm=distances, config=config,
            progress=lambda done, total: bar.update(task, completed=done, total=total),
        )
    frames = sum(c.result.frames for c in clips)
    render_s = sum(c.result.render_s for c in clips)
    console.print(
        f"wrote {len(clips)} clips ({frames} frames per camera) and {Path(out) / 'clips.csv'}; rendering "
        f"{frames * len(models) / max(render_s, 1e-9):.0f} frames/s without encoding",
        soft_wrap=True,
    )


@app.command("preview")
def preview(
    out: Path = typer.Option(..., help="PNG file to write (e.g. docs/render-wsss-cam1-1200.png)"),
    camera: str = typer.Option("wsss-cam1", help="Camera id"),
    time: str = typer.Option("12:00", "--time", help="Local clock time HH:MM"),
    main_nm: float = typer.Option(3.0, min=0.5, max=10.0, help="Distance to touchdown of the main frame"),
    seed: int = typer.Option(0, min=0, help="Seed of the approach and the noise"),
    aircraft: str = typer.Option("B738", help="Aircraft type code"),
    root: Path = root_option(),
) -> None:
    """A documentation still: a downscaled frame, an 8x inset around the aircraft, crops at 10, 6 and 1 NM."""
    import numpy as np

    from towerkit.files import write_png_atomic
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.sim.rendering.preview import preview_image
    from towerkit.sim.flight.trajectory import ApproachConfig, simulate_approach

    _config("mp4v", time)
    registry = _registry(root)
    descriptor = registry.camera(camera)
    airport_descriptor, (model,) = _setup(registry, descriptor.airport, descriptor.runway, [camera])
    kind = aircraft_type(aircraft)
    flight = ApproachConfig(aircraft=kind.code, fps=descriptor.fps)
    trajectory = simulate_approach(airport_descriptor, descriptor.runway, flight, np.random.default_rng(seed))
    image = preview_image(trajectory, model, kind, time, main_dtt_nm=main_nm, seed=seed)
    path = write_png_atomic(out, image)
    console.print(f"{path}  {image.shape[1]}x{image.shape[0]}  {path.stat().st_size / 1e3:.0f} KB", soft_wrap=True)
