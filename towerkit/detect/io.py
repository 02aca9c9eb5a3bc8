"""Detection and truth CSV files: one documented schema each, read with clear errors, written atomically
(towerkit.files).

Detections CSV (written by `towerkit detect`), one row per box, frames without boxes have no row:
    frame, t_s, camera_id, x_px, y_px, w_px, h_px, score, class_id
Truth CSV (written by the renderer next to a clip, or the dataset's boxes.csv), one row per aircraft and frame:
    frame, camera_id, dtt_nm, visible (0|1), true_x_px, true_y_px, true_w_px, true_h_px   (extra columns allowed;
    `scenario_id` selects one scenario when the file holds several)
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from towerkit.detect.detections import Detections
from towerkit.errors import DataError, preview
from towerkit.files import write_csv_atomic as write_csv_file

__all__ = ["DETECTION_COLUMNS", "TRUTH_COLUMNS", "detections_frame", "read_detections_csv", "read_truth_csv",
           "write_csv_atomic"]

DETECTION_COLUMNS = ("frame", "t_s", "camera_id", "x_px", "y_px", "w_px", "h_px", "score", "class_id")
TRUTH_COLUMNS = ("frame", "camera_id", "dtt_nm", "visible", "true_x_px", "true_y_px", "true_w_px", "true_h_px")


def detections_frame(rows: Iterable[tuple[int, float, str, Detections]]) -> pd.DataFrame:
    """A DETECTION_COLUMNS table from (frame, t_s, camera_id, detections) per video frame."""
    parts = []
    for frame, t_s, camera_id, dets in rows:
        n = len(dets)
        if n:
            parts.append(pd.DataFrame({
                "frame": np.full(n, frame, dtype=np.int64), "t_s": np.full(n, t_s, dtype=np.float64),
                "camera_id": [camera_id] * n,
                "x_px": dets.xywh[:, 0], "y_px": dets.xywh[:, 1], "w_px": dets.xywh[:, 2], "h_px": dets.xywh[:, 3],
                "score": dets.score, "class_id": dets.class_id,
            }))
    if not parts:
        return pd.DataFrame({c: pd.Series(dtype=_DTYPES[c]) for c in DETECTION_COLUMNS})
    return pd.concat(parts, ignore_index=True)[list(DETECTION_COLUMNS)]


_DTYPES = {"frame": "int64", "t_s": "float64", "camera_id": "object", "x_px": "float64", "y_px": "float64",
           "w_px": "float64", "h_px": "float64", "score": "float32", "class_id": "int32"}


def write_csv_atomic(table: pd.DataFrame, path: Path, float_format: str = "%.4f") -> None:
    """Write a detections (or scores) table with the detection CSVs' float format: towerkit.files.write_csv_atomic."""
    write_csv_file(path, table, float_format)


def read_csv_columns(path: Path | str, required: tuple[str, ...], what: str, text: tuple[str, ...] = ()
                     ) -> pd.DataFrame:
    """A CSV that must have the `required` columns (DataError naming the file and what is missing); camera_id and
    the `text` columns as text (an icao24 of digits stays '760001'). Shared by every reader of towerkit's CSV formats
    (detections, truth, the runtime's boxes, recordings)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{what} file {path} does not exist; pass the CSV written by the previous step")
    try:
        table = pd.read_csv(path, dtype={"camera_id": str, **{c: str for c in text}})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: not a readable CSV ({exc})") from None
    missing = [c for c in required if c not in table.columns]
    if missing:
        raise DataError(f"{path}: {what} CSV lacks column(s) {', '.join(missing)}; "
                        f"expected columns {', '.join(required)}")
    return table


def require_numbers(table: pd.DataFrame, path: Path | str, columns: Iterable[str], allow_nan: bool = False,
                    finite: bool = False) -> None:
    """Convert `columns` in place to numbers; the first bad cell is a DataError naming file, row and column
    (empty cells pass when `allow_nan`; with `finite`, infinities are bad too)."""
    for column in columns:
        values = pd.to_numeric(table[column], errors="coerce")
        bad = values.isna() & (table[column].notna() | (not allow_nan))
        if finite:
            bad |= np.isinf(values.to_numpy(dtype=float))
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            kind = "a finite number" if finite else "a number"
            raise DataError(f"{path}: row {row + 2}: {column} is {preview(table[column].iloc[row])}, not {kind}")
        table[column] = values


def read_detections_csv(path: Path) -> pd.DataFrame:
    """A detections CSV (DETECTION_COLUMNS), type-checked."""
    table = read_csv_columns(path, DETECTION_COLUMNS, "detections")
    require_numbers(table, Path(path), ("frame", "t_s", "x_px", "y_px", "w_px", "h_px", "score", "class_id"), False)
    table["frame"] = table["frame"].astype(np.int64)
    return table


def read_truth_csv(path: Path, camera_id: str | None = None, scenario_id: str | int | None = None
                   ) -> pd.DataFrame:
    """A truth CSV (TRUTH_COLUMNS), optionally narrowed to one camera and one scenario; invisible rows may have
    empty box columns."""
    path = Path(path)
    table = read_csv_columns(path, TRUTH_COLUMNS, "truth")
    if scenario_id is not None:
        if "scenario_id" not in table.columns:
            raise DataError(f"{path}: scenario_id {scenario_id!r} asked for, but the file has no scenario_id column")
        table = table[table["scenario_id"].astype(str) == str(scenario_id)]
    elif "scenario_id" in table.columns and table["scenario_id"].nunique() > 1:
        ids = ", ".join(map(str, sorted(table["scenario_id"].unique())[:5]))
        raise DataError(f"{path}: holds several scenarios ({ids}, ...); choose one with scenario_id")
    if camera_id is not None:
        if not (table["camera_id"] == camera_id).any():
            have = ", ".join(sorted(table["camera_id"].unique())) or "none"
            raise DataError(f"{path}: no rows for camera {camera_id!r}; cameras in the file: {have}")
        table = table[table["camera_id"] == camera_id]
    table = table.copy()
    require_numbers(table, path, ("frame", "visible", "dtt_nm"), False)
    require_numbers(table, path, ("true_x_px", "true_y_px", "true_w_px", "true_h_px"), True)
    table["frame"] = table["frame"].astype(np.int64)
    table["visible"] = table["visible"].astype(bool)
    return table.reset_index(drop=True)
