"""`towerkit airport ...`: create, show and validate airport descriptors."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from towerkit.cli.options import JSON_HELP, parse_numbers, print_json, root_option, validate_each
from towerkit.descriptors import Airport, Registry, load_airport
from towerkit.geo import METRES_PER_FT

app = typer.Typer(no_args_is_help=True, help="Airport descriptors (airports/<ICAO>.yaml).")
console = Console()


@app.command("show")
def show(
    icao: str = typer.Argument(..., help="ICAO code, e.g. WSSS"),
    root: Path = root_option(),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Summarise an airport: runways, ILS, approach fixes and the cameras watching each runway."""
    registry = Registry.discover(root)
    airport = registry.airport(icao)
    cameras = {r.designator: [c.id for c in registry.cameras_at(icao, r.designator)] for r in airport.runways}
    if as_json:
        print_json({"airport": airport.model_dump(mode="json"), "cameras": cameras,
                    "path": str(registry.paths.get(f"airport:{icao}", "")), "found_by": registry.source})
        return
    console.print(
        f"[bold]{airport.icao}[/bold] {airport.name}: elevation {airport.elevation_m:.1f} m MSL, "
        f"geoid undulation {airport.geoid_undulation_m:+.1f} m ({registry.paths.get(f'airport:{icao}', '')}, "
        f"found by {registry.source})", soft_wrap=True,
    )
    for runway in airport.runways:
        # One field per line: coordinates are never cut, whatever the terminal width.
        table = Table("runway " + runway.designator, "", show_header=True, box=None, pad_edge=False)
        table.columns[0].no_wrap = True
        t = runway.threshold
        table.add_row("threshold", f"{t.lat_deg:.6f}, {t.lon_deg:.6f}, {t.elevation_m:.1f} m MSL")
        table.add_row("course", f"{runway.course_deg:.2f} deg true")
        table.add_row("length x width", f"{runway.length_m:.0f} x {runway.width_m:.0f} m"
                      + (f" (displaced threshold {runway.displaced_threshold_m:.0f} m)" if runway.displaced_threshold_m else ""))
        table.add_row("glide path", f"{runway.ils.glide_slope_deg:.1f} deg, TCH {runway.ils.tch_m:.0f} m "
                      f"({runway.ils.tch_m / METRES_PER_FT:.0f} ft)")
        fixes = ", ".join(f"{f.name} {f.distance_nm:g} NM {'@' if f.kind == 'at' else '>='}{f.altitude_ft:.0f} ft"
                          for f in runway.approach)
        table.add_row("approach fixes", fixes or "-")
        table.add_row("cameras", ", ".join(cameras[runway.designator]) or "-")
        console.print(table)


@app.command("validate")
def validate(paths: list[Path] = typer.Argument(..., help="Airport YAML files")) -> None:
    """Validate airport descriptors; each problem is printed as file:line:col: field: message (exit 2)."""

    def check(path: Path) -> str:
        airport = load_airport(path)
        return f"{airport.icao}, {len(airport.runways)} runway ends"

    validate_each(paths, check)


@app.command("new")
def new(
    icao: str = typer.Argument(..., help="ICAO code of the new airport, e.g. EDDF"),
    name: str = typer.Option(..., "--name", help="Airport name, e.g. 'Frankfurt Main'"),
    runway: str = typer.Option(..., "--runway", help="Landing runway end, e.g. 26L"),
    threshold: str = typer.Option(..., "--threshold", help="Landing threshold as LAT,LON,ELEV_M (deg, deg, m MSL)"),
    course_deg: float = typer.Option(..., "--course", help="True course of the landing direction (deg)"),
    length_m: float = typer.Option(..., "--length-m", help="Runway length (m)"),
    width_m: float = typer.Option(45.0, "--width-m", help="Runway width (m)"),
    geoid_undulation_m: float = typer.Option(
        ..., "--geoid-undulation-m",
        help="Geoid undulation N (m) at the airport, h_ellipsoid = H_msl + N; e.g. EGM2008 from NGA's calculator",
    ),
    elevation_m: float = typer.Option(None, "--elevation-m", help="Airport elevation (m MSL; default: the threshold's)"),
    glide_slope_deg: float = typer.Option(3.0, "--glide-slope", help="Glide path angle (deg)"),
    tch_m: float = typer.Option(15.0, "--tch-m", help="Threshold crossing height (m)"),
    fap_nm: float = typer.Option(None, "--fap-nm", help="Final approach point: distance from the threshold (NM)"),
    fap_ft: float = typer.Option(None, "--fap-ft", help="FAP altitude (ft MSL; default: on the glide path at --fap-nm)"),
    root: Path = root_option(),
    out: Path = typer.Option(None, "--out", help="File to write (default: ROOT/airports/<ICAO>.yaml)"),
    force: bool = typer.Option(False, "--force", help="Replace an existing file"),
) -> None:
    """Write a new airport descriptor with one runway end, validated like any loaded descriptor."""
    from towerkit.descriptors.discovery import writable_root
    from towerkit.descriptors.writing import airport_path, descriptor_text, validated
    from towerkit.errors import DataError
    from towerkit.files import write_text_atomic

    lat, lon, elev = parse_numbers(threshold, "--threshold", ("LAT", "LON", "ELEV_M"))
    path = out or airport_path(writable_root(root), icao)
    if path.exists() and not force:
        raise DataError(f"{path}: already exists (give --force to replace it)")
    runway_doc = {
        "designator": runway, "threshold": {"lat_deg": lat, "lon_deg": lon, "elevation_m": elev},
        "course_deg": course_deg, "length_m": length_m, "width_m": width_m,
        "ils": {"glide_slope_deg": glide_slope_deg, "tch_m": tch_m},
    }
    document = {"icao": icao, "name": name, "elevation_m": elev if elevation_m is None else elevation_m,
                "geoid_undulation_m": geoid_undulation_m, "runways": [runway_doc]}
    if fap_ft is not None and fap_nm is None:
        raise DataError("--fap-ft needs --fap-nm (the FAP's distance from the threshold)")
    if fap_nm is not None:
        if fap_ft is None:
            fap_ft = _glide_path_altitude_ft(validated(Airport, document, str(path)), runway, fap_nm)
        runway_doc["approach"] = [{"name": "FAP", "distance_nm": fap_nm, "altitude_ft": round(fap_ft), "kind": "at"}]
    airport = validated(Airport, document, str(path))
    header = (f"{icao} {name}: written by `towerkit airport new`. Check every figure against the published AIP;\n"
              "add the other runway ends under runways: (each end is one landing direction).")
    write_text_atomic(path, descriptor_text(document, header))
    load_airport(path)  # the file reads back as the descriptor validated above
    r = airport.runway(runway)
    console.print(f"wrote {path}: {icao} {name}, runway {runway} threshold {lat:.6f}, {lon:.6f}, course {course_deg:g} deg, "
                  f"glide path {r.ils.glide_slope_deg:g} deg" + (f", FAP {fap_nm:g} NM at {fap_ft:.0f} ft" if fap_nm else ""),
                  soft_wrap=True)


def _glide_path_altitude_ft(airport: Airport, runway: str, distance_nm: float) -> float:
    """Altitude (ft MSL) of the glide path `distance_nm` before the threshold."""
    from towerkit.geo import METRES_PER_NM, RunwayFrame

    frame = RunwayFrame.of(airport, runway)
    up_m = float(frame.glide_path_up_m(-distance_nm * METRES_PER_NM))
    return (up_m + frame.runway.threshold.elevation_m) / METRES_PER_FT
