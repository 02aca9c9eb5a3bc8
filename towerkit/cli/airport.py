"""`towerkit airport ...`: show and validate airport descriptors."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from towerkit.descriptors import Registry, load_airport
from towerkit.errors import DescriptorError
from towerkit.geo import METRES_PER_FT

app = typer.Typer(no_args_is_help=True, help="Airport descriptors (airports/<ICAO>.yaml).")
console = Console()


@app.command("show")
def show(
    icao: str = typer.Argument(..., help="ICAO code, e.g. WSSS"),
    root: Path = typer.Option(None, help="Descriptor tree holding airports/ and cameras/ (default: the embedded one)"),
) -> None:
    """Summarise an airport: runways, ILS, approach fixes and the cameras watching each runway."""
    registry = Registry.from_root(root) if root else Registry.default()
    airport = registry.airport(icao)
    console.print(
        f"[bold]{airport.icao}[/bold] {airport.name}: elevation {airport.elevation_m:.1f} m MSL, "
        f"geoid undulation {airport.geoid_undulation_m:+.1f} m"
    )
    table = Table("runway", "threshold (lat, lon)", "elev m", "course deg", "length x width m", "ILS", "approach fixes", "cameras")
    for runway in airport.runways:
        fixes = ", ".join(f"{f.name} {f.distance_nm:g} NM {'@' if f.kind == 'at' else '>='}{f.altitude_ft:.0f} ft" for f in runway.approach)
        cameras = ", ".join(c.id for c in registry.cameras_at(icao, runway.designator)) or "-"
        table.add_row(
            runway.designator,
            f"{runway.threshold.lat_deg:.6f}, {runway.threshold.lon_deg:.6f}",
            f"{runway.threshold.elevation_m:.1f}",
            f"{runway.course_deg:.2f}",
            f"{runway.length_m:.0f} x {runway.width_m:.0f}" + (f" (displ. {runway.displaced_threshold_m:.0f})" if runway.displaced_threshold_m else ""),
            f"{runway.ils.glide_slope_deg:.1f} deg, TCH {runway.ils.tch_m:.0f} m ({runway.ils.tch_m / METRES_PER_FT:.0f} ft)",
            fixes or "-",
            cameras,
        )
    console.print(table)


@app.command("validate")
def validate(paths: list[Path] = typer.Argument(..., help="Airport YAML files")) -> None:
    """Validate airport descriptors; each problem is printed as file:line:col: field: message (exit 2)."""
    problems: list[str] = []
    for path in paths:
        try:
            airport = load_airport(path)
            console.print(f"ok: {path} ({airport.icao}, {len(airport.runways)} runway ends)")
        except DescriptorError as error:
            problems.extend(error.problems)
    if problems:
        raise DescriptorError("\n".join(problems), problems)
