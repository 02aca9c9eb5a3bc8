"""Where positions go: CSV, GeoJSON or JSON lines, one row per frame-set, never losing what was written.

Files are written to `<out>.partial` next to the target and renamed onto it at `close()`. Every row is flushed
as it is written, and the partial file is valid at every row boundary: a CSV simply ends after its last row, and
the GeoJSON writer keeps the closing `]}` after the last feature, stepping back over it for the next one. A run
killed half-way therefore leaves a readable `<out>.partial` holding every position it produced.

Row fields (docs/RUNTIME.md): frame, t_s, lat_deg, lon_deg, [h_ell_m, h_msl_m when the model regresses height],
along_m, cross_m, dtt_nm, n_cameras, cameras (ids joined by ';'), latency_ms; with the track filter (the default)
the position fields are the filtered track and raw_lat_deg, raw_lon_deg, [raw_h_ell_m], track (init, tracking,
coast, rejected, lost) follow. Frame-sets without a position keep their row with empty position fields (JSON
null; GeoJSON skips them: it has no feature without a geometry).
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Protocol

from towerkit.errors import DataError


@dataclass(frozen=True)
class PositionRow:
    """The runtime's result for one frame-set; position fields are None when no camera detected the aircraft."""

    frame: int
    t_s: float
    lat_deg: float | None
    lon_deg: float | None
    h_ell_m: float | None
    h_msl_m: float | None
    along_m: float | None
    cross_m: float | None
    dtt_nm: float | None
    cameras: tuple[str, ...]
    latency_ms: float
    #: The estimator's own (per-frame) position when the track filter replaced the fields above, and its status.
    raw_lat_deg: float | None = None
    raw_lon_deg: float | None = None
    raw_h_ell_m: float | None = None
    track: str | None = None

    @property
    def located(self) -> bool:
        return self.lat_deg is not None


def _columns(with_height: bool, with_track: bool = True) -> list[str]:
    height = ["h_ell_m", "h_msl_m"] if with_height else []
    track = ["raw_lat_deg", "raw_lon_deg", *(["raw_h_ell_m"] if with_height else []), "track"] if with_track else []
    return ["frame", "t_s", "lat_deg", "lon_deg", *height, "along_m", "cross_m", "dtt_nm", "n_cameras", "cameras",
            "latency_ms", *track]


_DIGITS = {"t_s": 4, "lat_deg": 8, "lon_deg": 8, "h_ell_m": 2, "h_msl_m": 2, "along_m": 2, "cross_m": 2, "dtt_nm": 4,
           "latency_ms": 3, "raw_lat_deg": 8, "raw_lon_deg": 8, "raw_h_ell_m": 2}


def row_values(row: PositionRow, with_height: bool, with_track: bool = True) -> dict[str, object]:
    """The row as plain values in column order (floats rounded to their column's resolution, None kept)."""
    values: dict[str, object] = {}
    for column in _columns(with_height, with_track):
        if column == "n_cameras":
            values[column] = len(row.cameras)
        elif column == "cameras":
            values[column] = ";".join(row.cameras)
        else:
            value = getattr(row, column)
            if isinstance(value, float):
                value = None if not math.isfinite(value) else round(value, _DIGITS.get(column, 6))
            values[column] = value
    return values


class Sink(Protocol):
    """Receives rows in frame order; `close()` finishes the output (rename into place); `abort()` removes an
    output no row was written to (a run that failed before its first frame)."""

    def write(self, row: PositionRow) -> None: ...

    def close(self) -> None: ...

    def abort(self) -> None: ...


class _PartialFile:
    """A text file written at `<path>.partial` and renamed onto `path` at close."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise DataError(f"output {self.path} is a directory; give a file name ending .csv, .geojson or .jsonl")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.partial = self.path.with_name(self.path.name + ".partial")
        self.handle: IO[str] = open(self.partial, "w", encoding="utf-8", newline="")
        self.closed = False

    def abort(self) -> None:
        """Close and delete the partial file (nothing is renamed into place)."""
        if self.closed:
            return
        self.closed = True
        self.handle.close()
        self.partial.unlink(missing_ok=True)

    def finish(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.handle.flush()
        os.fsync(self.handle.fileno())
        self.handle.close()
        os.replace(self.partial, self.path)


class CsvSink(_PartialFile):
    """CSV with a header; one flushed line per frame-set."""

    def __init__(self, path: Path, with_height: bool, with_track: bool = True) -> None:
        super().__init__(path)
        self.with_height, self.with_track = with_height, with_track
        self._writer = csv.writer(self.handle)
        self._writer.writerow(_columns(with_height, with_track))
        self.handle.flush()

    def write(self, row: PositionRow) -> None:
        values = row_values(row, self.with_height, self.with_track)
        self._writer.writerow(["" if v is None else v for v in values.values()])
        self.handle.flush()

    def close(self) -> None:
        self.finish()


class GeoJsonSink(_PartialFile):
    """A GeoJSON FeatureCollection of Point features (lon, lat[, h_ell_m]: RFC 7946 heights are ellipsoidal)."""

    _HEAD = '{"type": "FeatureCollection", "features": [\n'
    _TAIL = "\n]}\n"

    def __init__(self, path: Path, with_height: bool, properties: dict[str, object] | None = None,
                 with_track: bool = True) -> None:
        super().__init__(path)
        self.with_height, self.with_track = with_height, with_track
        head = self._HEAD
        if properties:
            head = '{"type": "FeatureCollection", "properties": ' + json.dumps(properties) + ', "features": [\n'
        self.handle.write(head)
        self._tail_at = self.handle.tell()
        self.handle.write(self._TAIL)
        self.handle.flush()
        self._count = 0

    def write(self, row: PositionRow) -> None:
        if not row.located:
            return
        values = row_values(row, self.with_height, self.with_track)
        coordinates = [values["lon_deg"], values["lat_deg"]]
        if self.with_height and values.get("h_ell_m") is not None:
            coordinates.append(values["h_ell_m"])
        properties = {k: v for k, v in values.items() if k not in ("lat_deg", "lon_deg")}
        feature = {"type": "Feature", "geometry": {"type": "Point", "coordinates": coordinates}, "properties": properties}
        self.handle.seek(self._tail_at)
        self.handle.write(("" if self._count == 0 else ",\n") + json.dumps(feature, allow_nan=False))
        self._tail_at = self.handle.tell()
        self.handle.write(self._TAIL)
        self.handle.flush()
        self._count += 1

    def close(self) -> None:
        self.finish()


class JsonLinesSink:
    """One JSON object per line (to a stream such as stdout, or a `.jsonl` file through the partial rename)."""

    def __init__(self, stream: IO[str] | None = None, with_height: bool = False, path: Path | None = None,
                 with_track: bool = True) -> None:
        self.with_height, self.with_track = with_height, with_track
        self._file = _PartialFile(path) if path is not None else None
        self.stream = self._file.handle if self._file is not None else (stream or sys.stdout)

    def write(self, row: PositionRow) -> None:
        self.stream.write(json.dumps(row_values(row, self.with_height, self.with_track), allow_nan=False) + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.finish()
        else:
            self.stream.flush()

    def abort(self) -> None:
        if self._file is not None:
            self._file.abort()


def open_sink(out: str | Path, with_height: bool, properties: dict[str, object] | None = None,
              with_track: bool = True) -> Sink:
    """`-` -> JSON lines on stdout; `*.csv`, `*.geojson` / `*.json`, `*.jsonl` -> that file (partial + rename).
    `with_track`: the raw_* and track columns of the track filter (match RuntimeConfig.track)."""
    if str(out) == "-":
        return JsonLinesSink(sys.stdout, with_height, with_track=with_track)
    path = Path(out)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return CsvSink(path, with_height, with_track)
    if suffix in (".geojson", ".json"):
        return GeoJsonSink(path, with_height, properties, with_track)
    if suffix in (".jsonl", ".ndjson"):
        return JsonLinesSink(with_height=with_height, path=path, with_track=with_track)
    raise DataError(f"output {path}: unknown format {suffix or '(no suffix)'!r}; use .csv, .geojson, .jsonl or - for stdout")
