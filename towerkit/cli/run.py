"""`towerkit run`: a bundle over camera videos (or a detections CSV) -> positions per frame. No torch.

Progress, warnings and the summary go to stderr, so `--out -` leaves stdout to the JSON lines.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from towerkit.errors import DataError, ModelMismatchError
from towerkit.runtime.outputs import refuse_inputs_as_outputs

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
    detections: list[Path] = typer.Option([], "--detections",
                                          help="Per-frame boxes CSV instead of videos (docs/RUNTIME.md); repeat to "
                                               "merge several (e.g. one per camera) by time"),
    site: Path = typer.Option(None, "--site", help="Site file (YAML: camera id -> feed URL, ${ENV} for secrets; "
                                                   "docs/RUNTIME.md): live feeds that reconnect"),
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
    smooth: float = typer.Option(None, "--smooth-s",
                                 help="Replay / analysis: write each row S seconds late with the fixed-lag "
                                      "smoother's position (smooth_lag_s says how much later data it used)"),
    temporal: str = typer.Option("track", "--temporal",
                                 help="Temporal estimator of the tracked position: track (the track filter over the "
                                      "per-frame estimate) or box-ekf (every camera's box through the camera model "
                                      "and the trained type's shape, seeded by it; docs/RUNTIME.md)"),
    latency: bool = typer.Option(True, "--latency/--no-latency",
                                 help="Write latency_ms; --no-latency: two runs of the same input are byte-identical"),
    detector_deadline: float = typer.Option(None, "--detector-deadline",
                                            help="Seconds a detector call may take before it is abandoned "
                                                 "(default 5 frame intervals, at least 1 s)"),
    aircraft_type: str = typer.Option(None, "--aircraft-type",
                                      help="ICAO type of the aircraft (from the flight plan, e.g. A359): the model "
                                           "reads range for that type's size (a model trained on one type only)"),
    start_time: str = typer.Option(None, "--start-time",
                                   help="UTC time of frame 0 of the files, ISO 8601 (2026-12-16T08:30:00Z): "
                                        "time_utc = start + t_s; live feeds use the wall clock without it"),
) -> None:
    """Locate the aircraft frame by frame from camera feeds with a bundle, writing WGS84 positions."""
    from rich.markup import escape
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from towerkit.bundle.load import open_bundle
    from towerkit.detect.settings import parse_settings
    from towerkit.runtime import RuntimeConfig, open_sink, run_detections, run_video
    from towerkit.runtime.feeds import open_video, video_properties
    from towerkit.runtime.loop import check_cameras
    from towerkit.runtime.time_utc import parse_start_time

    if sum((bool(video), bool(detections), site is not None)) != 1:
        raise DataError("give one of --video CAMERA_ID=PATH (one per camera), --site site.yaml or --detections boxes.csv")
    if annotate is not None and detections:
        raise DataError("--annotate needs the videos (--video); a detections CSV has no pixels to draw on")
    videos = _videos(video)
    refuse_inputs_as_outputs({"--out": out, "--annotate": annotate},
                             {**{f"--detections {p}": p for p in detections}, "--truth": truth, "--bundle": bundle,
                              **{f"--video {c}": p for c, p in videos.items()}})
    opened = open_bundle(bundle)
    with option_errors():
        spec = opened.detector.overridden(detector, mode) if detector is not None or mode is not None else None
        config = RuntimeConfig(onnx_threads=threads, max_frames=max_frames, stall_timeout_s=stall_timeout,
                               detector_settings=parse_settings(setting), detector=spec, track=track,
                               detector_deadline_s=detector_deadline,
                               start_utc=parse_start_time(start_time) if start_time is not None else None,
                               aircraft_type=aircraft_type, smooth_lag_s=smooth, temporal=temporal)
        if smooth is not None and not track:
            raise DataError("--smooth-s smooths the track filter's positions: it cannot run with --no-track")
        if temporal == "box-ekf" and (smooth is not None or not track):
            raise DataError("--temporal box-ekf is a temporal estimator of its own: it cannot run with "
                            + ("--smooth-s" if smooth is not None else "--no-track"))
    if temporal == "box-ekf" and opened.manifest.aircraft_shape is None:
        raise ModelMismatchError(f"{bundle}: --temporal box-ekf needs the bundle's aircraft shape (a single-type "
                                 "model's bundle, built by this towerkit); this bundle has none")
    if aircraft_type is not None:
        opened.positioner(1).size_scale(aircraft_type)  # a wrong or unusable type: one line, before any output
    total = None
    if videos:  # check what can be checked before any output file or progress bar exists
        check_cameras(opened, list(videos))
        counts = []
        for path in videos.values():
            if "://" not in path:
                capture = open_video(path)  # DataError naming a missing or unreadable file
                counts.append(video_properties(capture)[1])
                capture.release()
        total = max(counts) if counts and max(counts) > 0 else None
    loaded_site = None
    if site is not None:
        from towerkit.runtime.site import load_site

        loaded_site = load_site(site)  # checked before any output exists; never prints an expanded address
        check_cameras(opened, loaded_site.camera_ids)
    truth_positions = _truth(truth)
    properties = {"airport": opened.manifest.airport.icao, "runway": opened.runway, "bundle": str(bundle)}
    sink = open_sink(out, opened.manifest.output.with_height, properties, with_track=track, with_latency=latency)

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
            with stop_on_sigterm():
                if videos:
                    summary = run_video(opened, videos, [sink], config, warn, annotate, on_row, truth_positions)
                elif loaded_site is not None:
                    from towerkit.runtime.site import run_site

                    summary = run_site(opened, loaded_site, [sink], config, warn, annotate, on_row)
                else:
                    summary = run_detections(opened, detections, [sink], config, warn, on_row)
        except BrokenPipeError:  # `--out - | head`: the reader left; stop quietly like any Unix filter
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return
        except Terminated:
            raise SystemExit(143) from None
        except KeyboardInterrupt:
            raise SystemExit(130) from None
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
    for camera_id, count in summary.detector_failures.items():
        err_console.print(f"camera {camera_id}: {count} failed detector call(s)")
    for camera_id, count in summary.rejected_boxes.items():
        err_console.print(f"camera {camera_id}: {count} invalid box(es) discarded")
    if summary.refused_positions:
        err_console.print(f"{summary.refused_positions} estimate(s) outside the approach volume withheld")


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C so the run stops the same way (outputs kept as .partial)."""


@contextmanager
def stop_on_sigterm() -> Iterator[None]:
    """SIGTERM raises `Terminated` while the run is on (the previous handler is restored afterwards)."""
    def handler(signum, frame) -> None:
        raise Terminated()

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread (an embedding application): leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


_OPTIONS = {"onnx_threads": "--threads", "max_frames": "--max-frames", "stall_timeout_s": "--stall-timeout",
            "detector_deadline_s": "--detector-deadline", "mode": "--mode", "backend": "--detector",
            "smooth_lag_s": "--smooth-s", "temporal": "--temporal"}


@contextmanager
def option_errors() -> Iterator[None]:
    """A bad option value (pydantic's check) as one DataError line naming the option."""
    from pydantic import ValidationError

    try:
        yield
    except ValidationError as exc:
        first = exc.errors()[0]
        field = str(first["loc"][-1]) if first["loc"] else ""
        name = _OPTIONS.get(field, field)
        message = str(first["msg"]).removeprefix("Value error, ")
        raise DataError(f"{name}: {message} (got {first.get('input')!r})") from None
