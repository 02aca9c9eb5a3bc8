"""Where positions go: CSV, GeoJSON or JSON lines, one row per frame-set, never losing what was written.

Files are written to `<out>.partial` next to the target (created exclusively: a second run on the same output
fails) and renamed onto it only when the run is complete (fsync first). Every row is flushed as it is written, and
the partial file is valid at every row boundary: a CSV simply ends after its last row, and the GeoJSON writer
keeps the closing `]}` after the last feature, stepping back over it for the next one. A run interrupted (Ctrl-C,
SIGTERM, an error mid-run) or killed half-way therefore leaves a readable `<out>.partial` holding every position
it produced, and nothing at `<out>` that could pass for a complete run.

Row fields (docs/RUNTIME.md): frame, t_s, time_utc (ISO 8601, empty when unknown), lat_deg, lon_deg, [h_ell_m, h_msl_m when the model regresses height],
along_m, cross_m, dtt_nm, n_cameras, cameras (ids joined by ';'), camera_status, latency_ms; with the track filter (the default)
the position fields are the filtered track and raw_lat_deg, raw_lon_deg, [raw_h_ell_m], track (init, tracking,
coast, rejected, restart, lost), provisional (1 while the track is not confirmed) and track_id (one per track,
towerkit.runtime.track_ids) follow; latency_ms is left out with `with_latency=False` (`towerkit run
--no-latency`). Frame-sets without a position keep their row with empty position fields (JSON null; GeoJSON skips
them: it has no feature without a geometry); GeoJSON adds one LineString per track (towerkit.runtime.track_lines).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Protocol

from towerkit.errors import DataError
from towerkit.files import fsync_directory
from towerkit.runtime.track_lines import TrackLines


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
    #: True while the track is not yet confirmed (M of N consistent estimates) or was just restarted.
    provisional: bool | None = None
    #: ISO 8601 UTC time of the frame-set (towerkit.runtime.time_utc); None when neither a start time nor a
    #: live feed's wall clock gives one.
    time_utc: str | None = None
    #: Which track the filtered position belongs to (a new id per track: towerkit.runtime.track_ids).
    track_id: int | None = None
    #: `id=connected|reconnecting|stalled;...` of the cameras being read (video runs; towerkit.runtime.reconnect).
    camera_status: str | None = None
    #: With the track filter: the position's one-sigma and the derived quantities (towerkit.track.derived; the
    #: vertical ones only for models that regress height), each with its one-sigma.
    along_sigma_m: float | None = None
    cross_sigma_m: float | None = None
    gs_kt: float | None = None
    gs_sigma_kt: float | None = None
    tt_threshold_s: float | None = None
    tt_threshold_sigma_s: float | None = None
    vs_fpm: float | None = None
    vs_sigma_fpm: float | None = None
    gp_dev_ft: float | None = None
    gp_dev_sigma_ft: float | None = None
    gp_dev_dots: float | None = None
    gp_dev_sigma_dots: float | None = None
    #: How many seconds of later frames the position used: 0 live (the causal filter), S with `--smooth-s S`
    #: (the row was written S seconds after its frame, or at the end of the stream with what there was).
    smooth_lag_s: float | None = None

    @property
    def located(self) -> bool:
        return self.lat_deg is not None


#: The derived columns of a tracked row (towerkit.track.derived), the vertical ones only with height.
DERIVED_COLUMNS = ("along_sigma_m", "cross_sigma_m", "gs_kt", "gs_sigma_kt", "tt_threshold_s", "tt_threshold_sigma_s")
VERTICAL_COLUMNS = ("vs_fpm", "vs_sigma_fpm", "gp_dev_ft", "gp_dev_sigma_ft", "gp_dev_dots", "gp_dev_sigma_dots")


def _columns(with_height: bool, with_track: bool = True, with_latency: bool = True) -> list[str]:
    height = ["h_ell_m", "h_msl_m"] if with_height else []
    track = (["raw_lat_deg", "raw_lon_deg", *(["raw_h_ell_m"] if with_height else []), "track", "provisional",
              "track_id", *DERIVED_COLUMNS, *(VERTICAL_COLUMNS if with_height else ()), "smooth_lag_s"]
             if with_track else [])
    return ["frame", "t_s", "time_utc", "lat_deg", "lon_deg", *height, "along_m", "cross_m", "dtt_nm", "n_cameras",
            "cameras", "camera_status", *(["latency_ms"] if with_latency else []), *track]


_DIGITS = {"t_s": 4, "lat_deg": 8, "lon_deg": 8, "h_ell_m": 2, "h_msl_m": 2, "along_m": 2, "cross_m": 2, "dtt_nm": 4,
           "latency_ms": 3, "raw_lat_deg": 8, "raw_lon_deg": 8, "raw_h_ell_m": 2, "along_sigma_m": 2, "cross_sigma_m": 2,
           "gs_kt": 2, "gs_sigma_kt": 2, "tt_threshold_s": 2, "tt_threshold_sigma_s": 2, "vs_fpm": 1, "vs_sigma_fpm": 1,
           "gp_dev_ft": 1, "gp_dev_sigma_ft": 1, "gp_dev_dots": 3, "gp_dev_sigma_dots": 3, "smooth_lag_s": 3}


def row_values(row: PositionRow, with_height: bool, with_track: bool = True,
               with_latency: bool = True) -> dict[str, object]:
    """The row as plain values in column order (floats rounded to their column's resolution, None kept)."""
    values: dict[str, object] = {}
    for column in _columns(with_height, with_track, with_latency):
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
    """Receives rows in frame order; `close()` finishes a complete run's output (rename into place); `abort()`
    removes an output no row was written to (a run that failed before its first frame); `interrupt()` closes an
    incomplete run's output and leaves it at its `.partial` name (returned; None for a stream)."""

    def write(self, row: PositionRow) -> None: ...

    def close(self) -> None: ...

    def abort(self) -> None: ...

    def interrupt(self) -> Path | None: ...


class _PartialFile:
    """A file written at `<path>.partial` and renamed onto `path` only when the run completes (`finish`).

    The partial file is created with O_EXCL, so a second run on the same output fails at once instead of
    interleaving rows, and a partial file left by an interrupted run is never silently overwritten. Rows are
    written whole: a failed write (a full disk) is cut back to the last complete row before the error is raised."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise DataError(f"output {self.path} is a directory; give a file name ending .csv, .geojson or .jsonl")
        self.partial = self.path.with_name(self.path.name + ".partial")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            raise DataError(f"output {self.partial} exists: another run is writing {self.path}, or an earlier run "
                            "was interrupted (keep or remove that file, then run again)") from None
        except OSError as exc:
            raise DataError(f"output {self.path}: cannot create {self.partial.name} ({exc.strerror or exc})") from None
        self.handle: IO[bytes] = os.fdopen(fd, "wb")
        self.closed = False
        self.rows = 0

    def write_text(self, text: str, at: int | None = None) -> None:
        """Write `text` (at byte offset `at`, or the end) and flush; on failure cut back to where it started."""
        start = self.handle.tell() if at is None else at
        try:
            self.handle.seek(start)
            self.handle.write(text.encode("utf-8"))
            self.handle.flush()
        except OSError as exc:
            try:
                self.handle.truncate(start)
            except OSError:
                pass
            raise DataError(f"output {self.partial}: write failed ({exc.strerror or exc}); the {self.rows} rows "
                            "before it are kept") from None

    def abort(self) -> None:
        """Close and delete the partial file (nothing is renamed into place)."""
        if self.closed:
            return
        self.closed = True
        self.handle.close()
        self.partial.unlink(missing_ok=True)

    def interrupt(self) -> Path:
        """Close the partial file and leave it as it is (an incomplete run never takes the final name)."""
        if not self.closed:
            self.closed = True
            try:
                self.handle.flush()
                os.fsync(self.handle.fileno())
            finally:
                self.handle.close()
        return self.partial

    def finish(self) -> None:
        """The run is complete: fsync, rename onto the final name, fsync the directory (the rename survives a crash)."""
        if self.closed:
            return
        self.closed = True
        self.handle.flush()
        os.fsync(self.handle.fileno())
        self.handle.close()
        os.replace(self.partial, self.path)
        fsync_directory(self.path.parent)


class CsvSink(_PartialFile):
    """CSV with a header; one flushed line per frame-set."""

    def __init__(self, path: Path, with_height: bool, with_track: bool = True, with_latency: bool = True) -> None:
        super().__init__(path)
        self.with_height, self.with_track, self.with_latency = with_height, with_track, with_latency
        self.write_text(_csv_line(_columns(with_height, with_track, with_latency)))

    def write(self, row: PositionRow) -> None:
        values = row_values(row, self.with_height, self.with_track, self.with_latency)
        self.write_text(_csv_line(["" if v is None else int(v) if isinstance(v, bool) else v for v in values.values()]))
        self.rows += 1

    def close(self) -> None:
        self.finish()


def _csv_line(cells: list[object]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer).writerow(cells)
    return buffer.getvalue()


class GeoJsonSink(_PartialFile):
    """A GeoJSON FeatureCollection of Point features (lon, lat[, h_ell_m]: RFC 7946 heights are ellipsoidal) and,
    with the track filter, one LineString per track (written when the track ends)."""

    _HEAD = '{"type": "FeatureCollection", "features": [\n'
    _TAIL = "\n]}\n"

    def __init__(self, path: Path, with_height: bool, properties: dict[str, object] | None = None,
                 with_track: bool = True, with_latency: bool = True) -> None:
        super().__init__(path)
        self.with_height, self.with_track, self.with_latency = with_height, with_track, with_latency
        head = self._HEAD
        if properties:
            head = '{"type": "FeatureCollection", "properties": ' + json.dumps(properties) + ', "features": [\n'
        self.write_text(head)
        self._tail_at = self.handle.tell()
        self.write_text(self._TAIL)
        self._count = 0
        self._lines = TrackLines()

    def write(self, row: PositionRow) -> None:
        values = row_values(row, self.with_height, self.with_track, self.with_latency)
        coordinates = None
        if row.located:
            coordinates = [values["lon_deg"], values["lat_deg"]]
            if self.with_height and values.get("h_ell_m") is not None:
                coordinates.append(values["h_ell_m"])
        for line in self._lines.add(values, coordinates):  # a track that ended: its LineString
            self._append(line)
        if coordinates is None:
            return
        properties = {k: v for k, v in values.items() if k not in ("lat_deg", "lon_deg")}
        self._append({"type": "Feature", "geometry": {"type": "Point", "coordinates": coordinates},
                      "properties": properties})
        self.rows += 1

    def _append(self, feature: dict[str, object]) -> None:
        """One more feature, the closing `]}` rewritten after it (the file stays valid GeoJSON)."""
        text = ("" if self._count == 0 else ",\n") + json.dumps(feature, allow_nan=False)
        self.write_text(text + self._TAIL, at=self._tail_at)
        self._tail_at += len(text.encode("utf-8"))
        self._count += 1

    def close(self) -> None:
        if not self.closed:
            for line in self._lines.finish():  # the last track's LineString
                self._append(line)
        self.finish()


class JsonLinesSink:
    """One JSON object per line (to a stream such as stdout, or a `.jsonl` file through the partial rename)."""

    def __init__(self, stream: IO[str] | None = None, with_height: bool = False, path: Path | None = None,
                 with_track: bool = True, with_latency: bool = True) -> None:
        self.with_height, self.with_track, self.with_latency = with_height, with_track, with_latency
        self._file = _PartialFile(path) if path is not None else None
        self.partial = self._file.partial if self._file is not None else None
        self.stream = stream or sys.stdout

    def write(self, row: PositionRow) -> None:
        line = json.dumps(row_values(row, self.with_height, self.with_track, self.with_latency), allow_nan=False) + "\n"
        if self._file is not None:
            self._file.write_text(line)
            self._file.rows += 1
        else:
            self.stream.write(line)
            self.stream.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.finish()
        else:
            self.stream.flush()

    def abort(self) -> None:
        if self._file is not None:
            self._file.abort()

    def interrupt(self) -> Path | None:
        return self._file.interrupt() if self._file is not None else None


def open_sink(out: str | Path, with_height: bool, properties: dict[str, object] | None = None,
              with_track: bool = True, with_latency: bool = True) -> Sink:
    """`-` -> JSON lines on stdout; `*.csv`, `*.geojson` / `*.json`, `*.jsonl` -> that file (partial + rename).
    `with_track`: the raw_* and track columns of the track filter (match RuntimeConfig.track); `with_latency`
    False leaves latency_ms out, so two runs of the same input write byte-identical files."""
    if str(out) == "-":
        return JsonLinesSink(sys.stdout, with_height, with_track=with_track, with_latency=with_latency)
    path = Path(out)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return CsvSink(path, with_height, with_track, with_latency)
    if suffix in (".geojson", ".json"):
        return GeoJsonSink(path, with_height, properties, with_track, with_latency)
    if suffix in (".jsonl", ".ndjson"):
        return JsonLinesSink(with_height=with_height, path=path, with_track=with_track, with_latency=with_latency)
    raise DataError(f"output {path}: unknown format {suffix or '(no suffix)'!r}; use .csv, .geojson, .jsonl or - for stdout")


def refuse_inputs_as_outputs(outputs: dict[str, Path | str | None], inputs: dict[str, Path | str | None]) -> None:
    """DataError when an output (or its `.partial`) is the same file as an input: a run must never overwrite
    the recording or the boxes it reads. Compared by resolved path and, for existing files, by inode."""
    def same(a: Path, b: Path) -> bool:
        try:
            if a.exists() and b.exists():
                return os.path.samefile(a, b)
        except OSError:
            pass
        return a.resolve() == b.resolve()

    for out_name, out in outputs.items():
        if out is None or str(out) == "-":
            continue
        out_path = Path(out)
        for in_name, source in inputs.items():
            if source is None or "://" in str(source):
                continue
            in_path = Path(source)
            for candidate in (out_path, out_path.with_name(out_path.name + ".partial")):
                if same(candidate, in_path):
                    raise DataError(f"{out_name} {out_path} is the same file as {in_name} {in_path}; "
                                    "write the output to another file")
