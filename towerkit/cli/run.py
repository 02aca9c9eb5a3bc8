"""`towerkit run`: a bundle over camera videos (or a detections CSV) -> positions per frame. No torch.

Progress, warnings and the summary go to stderr, so `--out -` leaves stdout to the JSON lines.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from towerkit.errors import DataError

err_console = Console(stderr=True)


def _videos(items: list[str]) -> dict[str, str]:
    videos: dict[str, str] = {}
    for item in items:
        camera_id, sep, path = item.partition("=")
        if not sep or not camera_id or not path:
            raise DataError(f"--video must be CAMERA_ID=PATH (e.g. --video wsss-cam1=cam1.mp4); received {item!r}")
        if camera_id in videos:
            raise DataError(f"--video {camera_id} given twice ({videos[camera_id]} and {path})")
        videos[camera_id] = path
    return videos


def _truth(path: Path | None) -> dict[int, tuple[float, float, float]] | None:
    """frame -> (lat_deg, lon_deg, h_ell_m) from a truth.csv (the simulator's / renderer's), for --annotate."""
    if path is None:
        return None
    import pandas as pd

    if not path.is_file():
        raise DataError(f"--truth {path}: no such file")
    table = pd.read_csv(path)
    missing = [c for c in ("frame", "lat_deg", "lon_deg", "h_ell_m") if c not in table.columns]
    if missing:
        raise DataError(f"--truth {path}: missing column(s) {', '.join(missing)} (a truth.csv of `towerkit simulate`/render)")
    if "scenario_id" in table.columns and table["scenario_id"].nunique() > 1:
        raise DataError(f"--truth {path}: holds several scenarios; pass the truth of the one clip")
    return {int(r.frame): (float(r.lat_deg), float(r.lon_deg), float(r.h_ell_m)) for r in table.itertuples()}


def run(
    bundle: Path = typer.Option(..., "--bundle", help="Bundle directory or zip (towerkit bundle build)"),
    video: list[str] = typer.Option([], "--video", help="CAMERA_ID=PATH or URL of a feed (repeat per camera)"),
    detections: Path = typer.Option(None, "--detections", help="Per-frame boxes CSV instead of videos (docs/RUNTIME.md)"),
    out: str = typer.Option(..., "--out", help="tracks.csv, tracks.geojson, tracks.jsonl, or - for JSON lines on stdout"),
    annotate: Path = typer.Option(None, "--annotate", help="Also write the annotated video (e.g. annotated.mp4)"),
    truth: Path = typer.Option(None, "--truth", help="truth.csv of the clip: draw the true position too (--annotate)"),
    threads: int = typer.Option(1, "--threads", help="onnxruntime intra-op threads"),
    max_frames: int = typer.Option(None, "--max-frames", help="Stop after this many frame-sets"),
    stall_timeout: float = typer.Option(5.0, "--stall-timeout", help="Seconds without a frame before a camera is dropped"),
    setting: list[str] = typer.Option([], "--setting", help="Override a detector setting key=value (repeatable)"),
    detector: str = typer.Option(None, "--detector", help="Run another installed backend than the bundle's"),
    mode: str = typer.Option(None, "--mode", help="Override the detection mode: roi, tiled, direct or auto"),
    track: bool = typer.Option(True, "--track/--no-track",
                               help="Filter positions over time (lat/lon = track; raw_* = per-frame estimate)"),
) -> None:
    """Locate the aircraft frame by frame from camera feeds with a bundle, writing WGS84 positions."""
    from rich.markup import escape
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from towerkit.bundle.load import open_bundle
    from towerkit.detect.settings import parse_settings
    from towerkit.runtime import RuntimeConfig, open_sink, run_detections, run_video
    from towerkit.runtime.feeds import open_video, video_properties
    from towerkit.runtime.loop import check_cameras

    if bool(video) == (detections is not None):
        raise DataError("give either --video CAMERA_ID=PATH (one per camera) or --detections boxes.csv")
    if annotate is not None and detections is not None:
        raise DataError("--annotate needs the videos (--video); a detections CSV has no pixels to draw on")
    opened = open_bundle(bundle)
    spec = opened.detector.overridden(detector, mode) if detector is not None or mode is not None else None
    config = RuntimeConfig(onnx_threads=threads, max_frames=max_frames, stall_timeout_s=stall_timeout,
                           detector_settings=parse_settings(setting), detector=spec, track=track)
    total = None
    videos = _videos(video)
    if videos:  # check what can be checked before any output file or progress bar exists
        check_cameras(opened, list(videos))
        counts = []
        for path in videos.values():
            if "://" not in path:
                capture = open_video(path)  # DataError naming a missing or unreadable file
                counts.append(video_properties(capture)[1])
                capture.release()
        total = max(counts) if counts and max(counts) > 0 else None
    truth_positions = _truth(truth)
    properties = {"airport": opened.manifest.airport.icao, "runway": opened.runway, "bundle": str(bundle)}
    sink = open_sink(out, opened.manifest.output.with_height, properties, with_track=track)

    def warn(message: str) -> None:
        err_console.print(f"[yellow]warning:[/yellow] {escape(message)}")

    if max_frames is not None:
        total = min(total or max_frames, max_frames)
    columns = [TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("located {task.fields[located]}"), TimeElapsedColumn()]
    with Progress(*columns, console=err_console, transient=False) as progress:
        task = progress.add_task("frame-sets", total=total, located=0)
        located = 0

        def on_row(row) -> None:
            nonlocal located
            located += row.located
            progress.update(task, advance=1, located=located)

        try:
            if videos:
                summary = run_video(opened, videos, [sink], config, warn, annotate, on_row, truth_positions)
            else:
                summary = run_detections(opened, detections, [sink], config, warn, on_row)
        except BrokenPipeError:  # `--out - | head`: the reader left; stop quietly like any Unix filter
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return
    table = Table("stage", "median ms", "p95 ms", "n", title="per-stage times")
    for stage, values in sorted(summary.stages.items()):
        table.add_row(escape(stage), f"{values['median_ms']:.2f}", f"{values['p95_ms']:.2f}", str(values["n"]))
    err_console.print(table)
    err_console.print(
        f"{summary.frames} frame-sets ({summary.located} located) in {summary.wall_s:.1f} s = "
        f"{summary.frame_sets_per_s:.1f} frame-sets/s -> {out}" + (f", {annotate}" if annotate else "")
    )
    for camera_id, reason in summary.dropped.items():
        err_console.print(f"camera {camera_id} dropped ({reason})")
