"""`towerkit camera ...`: validate, list and check the coverage of camera descriptors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from towerkit.descriptors import Registry, load_camera
from towerkit.errors import DescriptorError

app = typer.Typer(no_args_is_help=True, help="Camera descriptors (cameras/<ICAO>/<camera-id>.yaml).")
console = Console()

DEFAULT_DISTANCES_NM = (0.5, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10)
B738_SPAN_M = 34.32  # OpenAP aircraft properties, B737-800 wing span


def _registry(root: Path | None) -> Registry:
    return Registry.from_root(root) if root else Registry.default()


@app.command("validate")
def validate(
    paths: list[Path] = typer.Argument(..., help="Camera YAML files"),
    root: Path = typer.Option(None, help="Descriptor tree for the cross-file checks (default: the embedded one)"),
) -> None:
    """Validate camera descriptors, including that their airport and runway exist (exit 2 on any problem)."""
    registry = _registry(root)
    problems: list[str] = []
    for path in paths:
        try:
            camera = load_camera(path)
            registry.check_camera(camera, path)
            k = camera.intrinsics
            console.print(f"ok: {path} ({camera.id} at {camera.airport} {camera.runway}, {k.width_px}x{k.height_px}, hfov {k.hfov_deg:.2f} deg)")
        except DescriptorError as error:
            problems.extend(error.problems)
    if problems:
        raise DescriptorError("\n".join(problems), problems)


@app.command("list")
def list_cameras(
    airport: str = typer.Option(None, help="Only cameras of this airport (ICAO)"),
    root: Path = typer.Option(None, help="Descriptor tree (default: the embedded one)"),
) -> None:
    """List cameras with their pose and field of view."""
    registry = _registry(root)
    cameras = registry.cameras_at(airport) if airport else sorted(registry.cameras.values(), key=lambda c: c.id)
    table = Table("id", "airport", "runway", "lat, lon", "height m MSL", "az / el / roll deg", "size px", "fx px", "hfov deg", "fps")
    for c in cameras:
        o, k = c.orientation, c.intrinsics
        table.add_row(
            c.id, c.airport, c.runway, f"{c.position.lat_deg:.6f}, {c.position.lon_deg:.6f}", f"{c.position.height_m:.1f}",
            f"{o.azimuth_deg:.2f} / {o.elevation_deg:.2f} / {o.roll_deg:.2f}", f"{k.width_px}x{k.height_px}",
            f"{k.fx_px:.0f}", f"{k.hfov_deg:.2f}", f"{c.fps:g}",
        )
    console.print(table)


@app.command("coverage")
def coverage(
    camera_id: str = typer.Argument(..., help="Camera id, e.g. wsss-cam1"),
    span_m: float = typer.Option(B738_SPAN_M, help="Wing span of the reference aircraft (default B737-800)"),
    root: Path = typer.Option(None, help="Descriptor tree (default: the embedded one)"),
) -> None:
    """Where the watched runway's nominal approach appears in the image, and how wide a B737 looks, by distance."""
    from towerkit.camera import CameraModel
    from towerkit.camera.coverage import approach_coverage
    from towerkit.geo import RunwayFrame

    registry = _registry(root)
    camera = registry.camera(camera_id)
    airport = registry.airport(camera.airport)
    model = CameraModel.from_descriptor(camera, airport)
    frame = RunwayFrame.of(airport, camera.runway)
    rows = approach_coverage(model, frame, np.array(DEFAULT_DISTANCES_NM, float), span_m)
    table = Table(
        "to touchdown NM", "height above thr m", "range m", "x px", "y px", "B737 width px", "in view",
        title=f"{camera.id}: nominal {airport.icao} {camera.runway} approach",
    )
    for row in rows:
        table.add_row(
            f"{row.dtt_nm:g}", f"{row.up_m:.0f}", f"{row.range_m:.0f}", f"{row.x_px:.1f}", f"{row.y_px:.1f}",
            f"{row.width_px:.1f}", "yes" if row.in_view else "[red]no[/red]",
        )
    console.print(table)
