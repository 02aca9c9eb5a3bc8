"""RUN/history.csv: one row per (phase, epoch, head) with loss, errors and the lat/lon MAPE curves (paper Fig. 7)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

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
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".history.", suffix=".tmp")
    os.close(fd)
    try:
        table.to_csv(tmp, index=False)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_history(path: Path) -> pd.DataFrame:
    return pd.read_csv(path)
