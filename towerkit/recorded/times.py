"""Absolute times of a recording: one canonical text form, two accepted inputs.

Why both: loggers write ISO 8601 (`2026-12-16T22:00:00.033333Z`, the canonical form towerkit writes), ADS-B tools
often write Unix epoch seconds (`1797458400.033333`). Either is read into float64 epoch seconds (resolution better
than a microsecond until 2100), so detections and surveillance of one recording may even use different forms. A time
without a zone is refused: a tower's local time is ambiguous.
"""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pandas as pd

from towerkit.errors import DataError, preview

#: Epoch seconds accepted: 1990-01-01 to 2100-01-01 (anything else is a unit mix-up, e.g. milliseconds).
MIN_EPOCH_S, MAX_EPOCH_S = 631152000.0, 4102444800.0
_ZONE = r"(?:[Zz]|[+-]\d\d:?\d\d)$"


def format_time_utc(epoch_s: float) -> str:
    """The canonical form: ISO 8601 UTC, microseconds, trailing Z."""
    moment = datetime.fromtimestamp(round(float(epoch_s) * 1e6) / 1e6, tz=timezone.utc)
    return moment.isoformat(timespec="microseconds").replace("+00:00", "Z")


def parse_times_utc(cells: pd.Series, path: Path | str, column: str = "time_utc") -> np.ndarray:
    """(R,) float64 epoch seconds of a CSV column (row r of the table is line r + 2 of the file); the first bad
    cell is one DataError naming file, line, column and rule."""
    text = cells.astype("string").str.strip()
    numeric = pd.to_numeric(text, errors="coerce").to_numpy(np.float64, na_value=np.nan)
    seconds = numeric.copy()
    iso = np.isnan(numeric) & text.notna().to_numpy() & (text != "").fillna(False).to_numpy()
    if iso.any():
        candidates = text[iso]
        zoned = candidates.str.contains(_ZONE, regex=True).fillna(False)
        parsed = pd.to_datetime(candidates.where(zoned), format="ISO8601", utc=True, errors="coerce")
        values = (parsed - pd.Timestamp(0, tz="UTC")).dt.total_seconds()
        seconds[iso] = values.to_numpy(np.float64, na_value=np.nan)
    bad = ~np.isfinite(seconds) | (seconds < MIN_EPOCH_S) | (seconds > MAX_EPOCH_S)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        cell = cells.iloc[row]
        rule = ("is empty" if pd.isna(cell) or not str(cell).strip() else f"is {preview(str(cell))}, not an ISO 8601 "
                "time with a zone (2026-12-16T22:00:00.033Z) or Unix epoch seconds between 1990 and 2100")
        raise DataError(f"{path}: row {row + 2}: {column} {rule}")
    return seconds
