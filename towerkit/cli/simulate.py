"""`towerkit simulate`: fly the scenario grid, observe it with the airport's cameras, write a box-level dataset."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from towerkit.cli.options import root_option

console = Console()


def simulate(
    airport: str = typer.Option("WSSS", help="Airport ICAO code (airports/<ICAO>.yaml)"),
    runway: str = typer.Option("02L", help="Landing runway end; every camera watching it observes the approaches"),
    scenarios: int = typer.Option(25, min=1, max=10000, help="Number of scenarios (cycled over the 5 times of day)"),
    seed: int = typer.Option(0, min=0, help="Master seed: the same seed gives byte-identical files"),
    out: Path = typer.Option(..., help="Dataset directory to write (manifest.json, scenarios.csv, truth.csv, boxes.csv)"),
    aircraft: str = typer.Option("B738", help="Aircraft type code (A320, A321, A333, A359, A388, B738, B744, B77W, "
                                              "B789, E190)"),
    fleet: str = typer.Option(None, "--fleet", help="Draw each scenario's type from a mix instead: 'default' "
                                                    "(docs/DATASET.md 'Fleet mixes') or TYPE=WEIGHT,... "
                                                    "(e.g. A320=0.5,A359=0.3,E190=0.2)"),
    every_type: bool = typer.Option(False, "--every-type", help="With --fleet: fly every scenario once per type "
                                                                "of the mix (a balanced training set)"),
    max_seconds: float = typer.Option(None, min=0.0, help="Keep only the first S seconds of each approach"),
    render: bool = typer.Option(False, "--render", help="Also render each scenario's video per camera (slow)"),
    recorded_out: Path = typer.Option(None, "--recorded-out", help="Also write the test scenarios as a recording "
                                      "directory (docs/DATASET.md, Recorded data): UTC boxes, 1 Hz ADS-B-like truth"),
    recorded_qnh: float = typer.Option(1021.0, "--recorded-qnh", min=870.0, max=1085.0,
                                       help="QNH (hPa) of the recording's barometric altitudes"),
    utc_offset_hours: float = typer.Option(0.0, "--utc-offset-hours", min=-14.0, max=14.0,
                                           help="The recording's local time (times of day) = UTC + this"),
    root: Path = root_option(),
    camera_ids: str = typer.Option(
        None, "--cameras", help="Comma-separated camera ids to observe with (default: every camera watching the runway)"
    ),
    approach_file: Path = typer.Option(
        None, "--approach", help="YAML or JSON of ApproachConfig fields (families, FTE, offsets, speeds, wind; "
        "docs/DATASET.md 'Approaches as flown'); aircraft and fps come from --aircraft and the cameras",
    ),
    detector_errors: Path = typer.Option(
        None, "--detector-errors", help="Draw the boxes from this detector error model (JSON of `towerkit detect-errors "
        "fit`) instead of the default noise model: train on what that detector gives",
    ),
) -> None:
    """Generate the dataset (docs/DATASET.md); prints rows written and frames with a detection per camera."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from towerkit.descriptors import Registry
    from towerkit.errors import DataError
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset
    from towerkit.sim.flight.trajectory import ApproachConfig

    registry = Registry.discover(root)
    airport_descriptor = registry.airport(airport)
    airport_descriptor.runway(runway)
    cameras = registry.cameras_at(airport, runway)
    if camera_ids:
        wanted = [c.strip() for c in camera_ids.split(",") if c.strip()]
        watching = {c.id: c for c in cameras}
        unknown = [c for c in wanted if c not in watching]
        if unknown:
            raise DataError(
                f"--cameras: {', '.join(unknown)} do not watch {airport} {runway} (available: {', '.join(watching) or 'none'})"
            )
        cameras = [watching[c] for c in sorted(wanted)]
    if not cameras:
        raise DataError(f"no camera watches {airport} {runway} (add cameras/{airport}/<id>.yaml with runway: {runway})")
    rates = sorted({c.fps for c in cameras})
    if len(rates) != 1:
        raise DataError(f"the cameras watching {airport} {runway} run at different frame rates {rates}; one dataset has one rate")
    code = aircraft_type(aircraft).code
    approach = ApproachConfig(aircraft=code, fps=rates[0]) if approach_file is None else load_approach(approach_file, code, rates[0])
    mix = None
    if every_type and fleet is None:
        raise DataError("--every-type needs --fleet (the mix whose types each scenario is flown by)")
    if fleet is not None:
        from towerkit.sim.flight.fleet import parse_fleet

        try:
            mix = parse_fleet(fleet)
        except ValueError as exc:
            raise DataError(f"--fleet: {str(exc).splitlines()[-1].strip()}") from None
    errors = None
    if detector_errors is not None:
        from towerkit.detect.fitted_errors import read_fitted_errors

        errors = read_fitted_errors(detector_errors)
    config = DatasetConfig(
        n_scenarios=scenarios, seed=seed, approach=approach, max_seconds=max_seconds if max_seconds else None, fleet=mix,
        fleet_every_type=every_type, detector_errors=errors,
    )
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=True) as bar:
        task = bar.add_task(f"simulating {airport} {runway}", total=scenarios)

        def advance(done: int, total: int, scenario_id: str) -> None:
            bar.update(task, completed=done, description=f"simulated {scenario_id}")

        summary = generate_dataset(airport_descriptor, runway, cameras, config, out, progress=advance)
    frames = summary.truth_rows
    detections = ", ".join(f"{cid} {n}/{frames}" for cid, n in summary.detected.items())
    console.print(
        f"wrote {summary.n_scenarios} scenarios, {summary.truth_rows} truth rows, {summary.boxes_rows} box rows "
        f"(frames with a detection: {detections}) to {summary.out_dir} in {summary.seconds:.1f} s",
        soft_wrap=True,
    )
    if recorded_out is not None:
        from towerkit.recorded import RecordingWriteConfig, write_recording

        write_recording(summary.out_dir, recorded_out,
                        RecordingWriteConfig(qnh_hpa=recorded_qnh, utc_offset_hours=utc_offset_hours))
        console.print(f"wrote the test scenarios as a recording to {recorded_out}", soft_wrap=True)
    if render:
        _render(summary.out_dir, airport_descriptor, cameras, max_seconds if max_seconds else None)


def load_approach(path: Path, aircraft: str, fps: float):  # type: ignore[no-untyped-def]
    """The ApproachConfig of an --approach file (yaml.safe_load, validated by pydantic; one `file:line:col: field:
    rule` line per problem, exit 2). aircraft and fps are the command's (--aircraft, the cameras' frame rate): a
    file that sets them is refused rather than silently overridden."""
    from towerkit.descriptors import load_model
    from towerkit.errors import DataError
    from towerkit.sim.flight.trajectory import ApproachConfig

    loaded = load_model(Path(path), ApproachConfig)
    fixed = sorted(loaded.model_fields_set & {"aircraft", "fps"})
    if fixed:
        source = "--aircraft" if fixed[0] == "aircraft" else "the cameras' frame rate"
        raise DataError(f"{path}: {fixed[0]}: set by {source}, not by the approach file (remove it)")
    return ApproachConfig.model_validate({**loaded.model_dump(), "aircraft": aircraft, "fps": fps})


def _render(dataset_dir: Path, airport, cameras, max_seconds: float | None) -> None:  # type: ignore[no-untyped-def]
    """Render every scenario's video per camera (towerkit.sim.rendering.render) from the dataset just written."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from towerkit.sim.rendering.dataset_video import render_dataset_videos

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=True) as bar:
        task = bar.add_task("rendering", total=None)

        def advance(scenario_id: str, done: int, total: int) -> None:
            bar.update(task, completed=done, total=total, description=f"rendering {scenario_id}")

        result = render_dataset_videos(dataset_dir, airport, cameras, max_seconds=max_seconds, progress=advance)
    count = sum(len(v) for v in result.videos.values())
    frames = sum(result.frames.values())
    console.print(f"rendered {count} videos ({frames} frames per camera) to {Path(dataset_dir) / 'video'}", soft_wrap=True)
