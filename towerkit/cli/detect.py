"""`towerkit detect`, `towerkit detect-eval` and `towerkit detectors list`: thin wrappers over towerkit.detect.

Registered in main.py as two commands and one group:
    app.command("detect")(detect.detect)
    app.command("detect-eval")(detect.detect_eval)
    app.add_typer(detect.detectors_app, name="detectors")
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from towerkit.cli.options import JSON_HELP, print_json
from towerkit.errors import DetectorError

console = Console()
detectors_app = typer.Typer(no_args_is_help=True, help="Detector backends (entry points towerkit.detectors).")


def detect(
    video: Path = typer.Argument(..., help="Video file of one camera (mp4/avi)"),
    camera: str = typer.Option(..., "--camera", help="Camera id written into every row (e.g. wsss-cam1)"),
    detector: str = typer.Option(None, "--detector", help="Backend name (`towerkit detectors list`; default "
                                                             "contrast, or the bundle's)"),
    setting: list[str] = typer.Option([], "--setting", help="Backend setting key=value (repeatable)"),
    out: Path = typer.Option(..., "--out", help="Detections CSV to write"),
    mode: str = typer.Option(None, "--mode", help="auto | direct | tiled | roi (default auto, or the bundle's)"),
    max_frames: int = typer.Option(None, "--max-frames", min=1, help="Stop after this many frames"),
    temporal: int = typer.Option(None, "--temporal", min=1, max=64,
                                 help="Detect on a running mean of ~N frames (fixed camera; 1 = off; "
                                      "default: the backend's own, 6 for contrast, as bundles and the runtime)"),
    bundle: Path = typer.Option(None, "--bundle",
                                help="Detect as this bundle's detector.json says (what `towerkit run` does); "
                                     "--detector/--mode/--temporal/--setting override it"),
    chosen: Path = typer.Option(None, "--chosen", help="Also write the box chosen as the aircraft in each frame "
                                                       "(what `towerkit run` positions), same columns"),
) -> None:
    """Detect aircraft in every frame of VIDEO and write one CSV row per box."""
    from towerkit.detect.run import detect_video
    from towerkit.detect.settings import parse_settings
    from towerkit.detect.spec import MODES, DetectorSpec

    if mode is not None and mode not in MODES:
        raise DetectorError(f"--mode must be one of {', '.join(MODES)}; received {mode!r}")
    if bundle is not None:
        from towerkit.bundle.load import open_bundle

        base = open_bundle(bundle).detector
    else:
        base = DetectorSpec(backend="contrast", mode="auto")
    spec = base.overridden(detector, mode, temporal).with_settings(parse_settings(setting))
    bar = Progress(TextColumn("detect"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), console=console,
                   transient=True)
    task = bar.add_task("frames", total=None, start=False)

    def progress(done: int, total: int) -> None:
        if not console.is_terminal:  # a log file gets the summary line only
            return
        if not bar.live.is_started:  # started on the first frame, so a bad argument prints only its error
            bar.start()
        bar.update(task, completed=done, total=total or None)

    try:
        run = detect_video(video, camera, spec, out, max_frames=max_frames, progress=progress, chosen_out=chosen)
    finally:
        if bar.live.is_started:
            bar.stop()
    console.print(f"{run.out}: {run.boxes} boxes in {run.frames_with_boxes}/{run.frames} frames "
                  f"({run.detector}, {run.mode}, {run.ms_per_frame:.1f} ms/frame)", soft_wrap=True)


def detect_eval(
    detections: Path = typer.Option(..., "--detections", help="Detections CSV from `towerkit detect`"),
    truth: Path = typer.Option(..., "--truth", help="Truth CSV (frame, camera_id, dtt_nm, visible, true_*_px)"),
    camera: str = typer.Option(None, "--camera", help="Score only this camera"),
    scenario: str = typer.Option(None, "--scenario", help="Scenario id, when the truth file holds several"),
    min_gate_px: float = typer.Option(3.0, "--min-gate-px", min=0.0, help="Smallest match radius (px)"),
    csv_out: Path = typer.Option(None, "--csv", help="Also write the table to this CSV"),
) -> None:
    """Recall, precision, centre error and false detections per distance bin (0,2], ..., (8,10] NM."""
    from towerkit.detect.io import write_csv_atomic
    from towerkit.detect.scores import score_files

    scores = score_files(detections, truth, camera, scenario, min_gate_px)
    from towerkit.geo.bins import bin_title

    table = Table("to touchdown", "frames", "visible", "found", "recall", "precision", "centre err med px",
                  "p95 px", "w err med px", "h err med px", "false / 100 frames")
    for row in scores.table.itertuples(index=False):
        table.add_row(row.bin_nm if row.bin_nm == "all" else bin_title(row.bin_nm), str(row.frames), str(row.visible), str(row.found), _pct(row.recall),
                      _pct(row.precision), _num(row.centre_err_median_px), _num(row.centre_err_p95_px),
                      _num(row.w_err_median_px), _num(row.h_err_median_px), _num(row.false_per_100_frames))
    console.print(table)
    if scores.ignored_detections:
        console.print(f"{scores.ignored_detections} detections lie in frames the truth does not list (ignored)",
                      soft_wrap=True)
    if csv_out is not None:
        write_csv_atomic(scores.table, csv_out)


@detectors_app.command("list")
def list_detectors(
    check: bool = typer.Option(False, "--check", help="Import every backend to show broken plugins"),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Installed detector backends: name, distribution, version and status."""
    from dataclasses import asdict

    from towerkit.detect.registry import list_detectors as entries

    found = entries(check=check)
    if as_json:
        print_json([asdict(entry) for entry in found])
        return
    table = Table("name", "distribution", "version", "status", "target / error")
    for entry in found:
        table.add_row(entry.name, entry.distribution, entry.version, entry.status, entry.error or entry.target)
    console.print(table)


@detectors_app.command("show")
def show_detector(
    name: str = typer.Argument(..., help="Backend name (`towerkit detectors list`) or module:callable"),
    as_json: bool = typer.Option(False, "--json", help="Print only the settings' JSON schema"),
) -> None:
    """A backend's settings: name, type, default and description of each, from its settings model."""
    from towerkit.detect.registry import default_registry, settings_schema

    registry = default_registry()
    entry = registry.entry(name)
    schema = settings_schema(registry.factory(name))
    if as_json:
        print_json(schema)
        return
    console.print(f"[bold]{entry.name}[/bold] ({entry.target}, {entry.distribution} {entry.version})", soft_wrap=True)
    if schema is None:
        console.print("this backend declares no settings model (factory.settings_model)")
        return
    table = Table("setting", "type", "default", "required", "description")
    table.columns[0].no_wrap = True
    required = set(schema.get("required", ()))
    for key, field in schema.get("properties", {}).items():
        table.add_row(key, _schema_type(field), json.dumps(field["default"]) if "default" in field else "-",
                      "yes" if key in required else "", field.get("description", ""))
    console.print(table)


def _schema_type(field: dict) -> str:
    """'integer', 'array of string | null', ... from one JSON-schema property."""
    if "anyOf" in field:
        return " | ".join(_schema_type(option) for option in field["anyOf"])
    if "enum" in field or "const" in field:
        return " | ".join(json.dumps(v) for v in field.get("enum", [field.get("const")]))
    kind = field.get("type", "any")
    if kind == "array" and isinstance(field.get("items"), dict):
        return f"array of {_schema_type(field['items'])}"
    return str(kind)


def _pct(value: float) -> str:
    return "-" if value is None or math.isnan(value) else f"{100 * value:.1f}%"


def _num(value: float) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:.2f}"
