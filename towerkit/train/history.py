"""RUN/history.csv: one row per (phase, epoch, head) with loss, errors and the lat/lon MAPE curves (paper Fig. 7)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from towerkit.files import write_csv_atomic

COLUMNS = (
    "phase", "epoch", "head", "lr", "train_loss", "val_loss", "val_mean_error_m", "val_median_error_m",
    "val_mape_lat_pct", "val_mape_lon_pct", "n", "elapsed_s",
)


def write_history(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """Write the rows atomically with the documented columns first (epoch 0 = the weights a phase started from)."""
    table = pd.DataFrame(list(rows))
    for column in COLUMNS:
        if column not in table.columns:
            table[column] = pd.NA
    table = table[list(COLUMNS) + [c for c in table.columns if c not in COLUMNS]]
    write_csv_atomic(path, table)


def read_history(path: Path) -> pd.DataFrame:
    return pd.read_csv(path)
