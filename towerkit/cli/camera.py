"""`towerkit camera ...`: create, validate, list and check the coverage of camera descriptors.

`camera add` / `camera remove` / `camera register` (towerkit.cli.train, train-side) change a trained model's cameras;
`camera register` is `camera new` followed by `camera add` for a user who has recorded boxes of the new camera.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from towerkit.camera.placement import B738_SPAN_M, COVERAGE_DISTANCES_NM
from towerkit.cli.options import JSON_HELP, parse_numbers, parse_size, print_json, root_option, validate_each
from towerkit.descriptors import Registry, load_camera
from towerkit.errors import DescriptorError

app = typer.Typer(no_args_is_help=True, help="Camera descriptors (cameras/<ICAO>/<camera-id>.yaml).")
console = Console()


@app.command("validate")
def validate(
    paths: list[Path] = typer.Argument(..., help="Camera YAML files"),
    root: Path = root_option(),
) -> None:
    """Validate camera descriptors, including that their airport and runway exist (exit 2 on any problem)."""
    registry = Registry.discover(root)

    def check(path: Path) -> str:
        camera = load_camera(path)
        registry.check_camera(camera, path)
        k = camera.intrinsics
        return f"{camera.id} at {camera.airport} {camera.runway}, {k.width_px}x{k.height_px}, hfov {k.hfov_deg:.2f} deg"

    validate_each(paths, check)


@app.command("list")
def list_cameras(
    airport: str = typer.Option(None, help="Only cameras of this airport (ICAO)"),
    root: Path = root_option(),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """List cameras with their pose and field of view."""
    registry = Registry.discover(root)
    cameras = registry.cameras_at(airport) if airport else sorted(registry.cameras.values(), key=lambda c: c.id)
    if as_json:
        print_json([{**c.model_dump(mode="json"), "hfov_deg": c.intrinsics.hfov_deg, "path": str(registry.path_of(c.id))}
                    for c in cameras])
        return
    table = Table("id", "airport", "runway", "lat, lon", "height m MSL", "az / el / roll deg", "size px", "fx px", "hfov deg", "fps")
    for c in cameras:
        o, k = c.orientation, c.intrinsics
        table.add_row(
            c.id, c.airport, c.runway, f"{c.position.lat_deg:.6f}, {c.position.lon_deg:.6f}", f"{c.position.height_m:.1f}",
            f"{o.azimuth_deg:.2f} / {o.elevation_deg:.2f} / {o.roll_deg:.2f}", f"{k.width_px}x{k.height_px}",
            f"{k.fx_px:.0f}", f"{k.hfov_deg:.2f}", f"{c.fps:g}",
        )
    console.print(table)


def _coverage_rows(camera: Any, airport: Any, distances_nm: tuple[float, ...], span_m: float) -> list[Any]:
    from towerkit.camera import CameraModel
    from towerkit.camera.coverage import approach_coverage
    from towerkit.geo import RunwayFrame

    model = CameraModel.from_descriptor(camera, airport)
    return approach_coverage(model, RunwayFrame.of(airport, camera.runway), np.array(distances_nm, float), span_m)


def _coverage_table(title: str, rows: list[Any]) -> Table:
    table = Table("to touchdown NM", "height above thr m", "range m", "x px", "y px", "B737 width px", "in view", title=title)
    for row in rows:
        table.add_row(
            f"{row.dtt_nm:g}", f"{row.up_m:.0f}", f"{row.range_m:.0f}", f"{row.x_px:.1f}", f"{row.y_px:.1f}",
            f"{row.width_px:.1f}", "yes" if row.in_view else "[red]no[/red]",
        )
    return table


def _rows_json(rows: list[Any]) -> list[dict[str, Any]]:
    from dataclasses import asdict

    return [asdict(row) for row in rows]


@app.command("coverage")
def coverage(
    camera_id: str = typer.Argument(..., help="Camera id, e.g. wsss-cam1"),
    span_m: float = typer.Option(B738_SPAN_M, help="Wing span of the reference aircraft (default B737-800)"),
    root: Path = root_option(),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Where the watched runway's nominal approach appears in the image, and how wide a B737 looks, by distance."""
    registry = Registry.discover(root)
    camera = registry.camera(camera_id)
    airport = registry.airport(camera.airport)
    rows = _coverage_rows(camera, airport, COVERAGE_DISTANCES_NM, span_m)
    if as_json:
        print_json({"camera": camera.id, "airport": airport.icao, "runway": camera.runway, "rows": _rows_json(rows)})
        return
    console.print(_coverage_table(f"{camera.id}: nominal {airport.icao} {camera.runway} approach", rows))


def new_camera(
    camera_id: str, airport_icao: str, runway: str, at: str, hfov_deg: float | None, fx_px: float | None, size: str,
    aim_nm: float, roll_deg: float, fps: float, root: Path | None, out: Path | None, force: bool,
    registry: Registry | None = None,
) -> Path:
    """Build, check and write a camera descriptor aimed at the approach (the body of `camera new`)."""
    from towerkit.camera.placement import aim_at_approach, coverage_problem
    from towerkit.descriptors import Camera
    from towerkit.descriptors.discovery import writable_root
    from towerkit.descriptors.models import Position
    from towerkit.descriptors.writing import camera_path, descriptor_text, validated
    from towerkit.errors import DataError
    from towerkit.detect.noise import NoiseConfig
    from towerkit.files import write_text_atomic

    if (hfov_deg is None) == (fx_px is None):
        raise DataError("give exactly one of --hfov DEG or --fx PX")
    lat, lon, height = parse_numbers(at, "--at", ("LAT", "LON", "HEIGHT_M"))
    width_px, height_px = parse_size(size)
    registry = registry or Registry.discover(root)
    airport = registry.airport(airport_icao)
    airport.runway(runway)  # names the available runway ends
    path = out or camera_path(writable_root(root), airport.icao, camera_id)
    if camera_id in registry.cameras and registry.path_of(camera_id).resolve() != path.resolve():
        raise DescriptorError(f"{path}: id: camera id {camera_id!r} already used by {registry.path_of(camera_id)}")
    if path.exists() and not force:
        raise DataError(f"{path}: already exists (give --force to replace it)")
    position = {"lat_deg": lat, "lon_deg": lon, "height_m": height}
    aim = aim_at_approach(validated(Position, position, "--at"), airport, runway, aim_nm)
    intrinsics: dict[str, Any] = {"width_px": width_px, "height_px": height_px}
    intrinsics.update({"hfov_deg": hfov_deg} if hfov_deg is not None else {"fx_px": fx_px, "fy_px": fx_px})
    document = {
        "id": camera_id, "airport": airport.icao, "runway": runway, "position": position,
        "orientation": {"azimuth_deg": round(aim.azimuth_deg, 4), "elevation_deg": round(aim.elevation_deg, 4),
                        "roll_deg": roll_deg},
        "intrinsics": intrinsics, "fps": fps,
    }
    camera = validated(Camera, document, str(path))
    distances = tuple(sorted({*COVERAGE_DISTANCES_NM, float(aim_nm)}))
    rows = _coverage_rows(camera, airport, distances, B738_SPAN_M)
    console.print(_coverage_table(f"{camera.id}: nominal {airport.icao} {runway} approach, aimed at {aim_nm:g} NM", rows))
    problem = coverage_problem(aim, rows, NoiseConfig().min_width_px)
    if problem:
        raise DescriptorError(f"camera {camera_id} cannot see the {airport.icao} {runway} approach: {problem}; not written")
    header = (f"{camera_id}: written by `towerkit camera new`, aimed at the nominal {airport.icao} {runway} approach\n"
              f"{aim_nm:g} NM before touchdown ({aim.range_m:.0f} m away). Replace the pose by the surveyed one when known.")
    write_text_atomic(path, descriptor_text(document, header))
    load_camera(path)  # the file reads back as the descriptor validated above
    seen = [r.dtt_nm for r in rows if r.in_view]
    console.print(f"wrote {path}: azimuth {aim.azimuth_deg:.2f} deg, elevation {aim.elevation_deg:.2f} deg, "
                  f"hfov {camera.intrinsics.hfov_deg:.2f} deg; approach in view from {min(seen):g} to {max(seen):g} NM",
                  soft_wrap=True)
    return path


# The pose and lens options `camera new` and `camera register` share (typer reads them as defaults).
AT_OPTION = typer.Option(..., "--at", help="Camera position as LAT,LON,HEIGHT_M (deg, deg, m MSL)")
HFOV_OPTION = typer.Option(None, "--hfov", help="Horizontal field of view (deg); or give --fx")
FX_OPTION = typer.Option(None, "--fx", help="Focal length (px); or give --hfov")
SIZE_OPTION = typer.Option("1920x1080", "--size", help="Image size WIDTHxHEIGHT (px)")
AIM_OPTION = typer.Option(5.0, "--aim-nm", help="Point the optical axis at the nominal approach this far before touchdown (NM)")
ROLL_OPTION = typer.Option(0.0, "--roll", help="Roll about the optical axis (deg)")
FPS_OPTION = typer.Option(30.0, "--fps", help="Frame rate")


@app.command("new")
def new(
    camera_id: str = typer.Argument(..., help="New camera id, a lowercase slug, e.g. eddf-cam1"),
    airport: str = typer.Option(..., "--airport", help="Airport ICAO code"),
    runway: str = typer.Option(..., "--runway", help="Runway end whose approach the camera watches"),
    at: str = AT_OPTION,
    hfov: float = HFOV_OPTION,
    fx: float = FX_OPTION,
    size: str = SIZE_OPTION,
    aim_nm: float = AIM_OPTION,
    roll: float = ROLL_OPTION,
    fps: float = FPS_OPTION,
    root: Path = root_option(),
    out: Path = typer.Option(None, "--out", help="File to write (default: ROOT/cameras/<ICAO>/<ID>.yaml)"),
    force: bool = typer.Option(False, "--force", help="Replace an existing file"),
) -> None:
    """Write a camera descriptor aimed at the approach: prints the coverage table and refuses a camera that cannot
    see the approach."""
    new_camera(camera_id, airport, runway, at, hfov, fx, size, aim_nm, roll, fps, root, out, force)
