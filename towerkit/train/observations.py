"""Recorded detections + truth positions for add-camera training (`towerkit camera add --observations CSV`).

CSV columns (one row per camera per frame; header required):

    frame      int      frame index (frames with the same index, within a scenario, form one frame-set)
    t_s        float    time of the frame in seconds (informational)
    camera_id  str      the new camera and, where available, the model's existing cameras at the same frames
    x_px, y_px, w_px, h_px   float  detected box (centre and size, full-frame pixels); all empty = not detected
    lat_deg, lon_deg, h_ell_m float truth position of the aircraft (WGS84, ellipsoidal height)
    scenario_id str  optional: recording / approach id (default: one recording "obs")

Rows of the existing cameras make the consistency term and the "new camera with the others" estimator loss
possible; a CSV with only the new camera's rows still trains it (alone).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from towerkit.data import BOX_FIELDS, FrameSets, pivot_boxes
from towerkit.errors import DataError
from towerkit.geo import RunwayFrame

OBSERVATION_COLUMNS = ("frame", "t_s", "camera_id", "x_px", "y_px", "w_px", "h_px", "lat_deg", "lon_deg", "h_ell_m")
#: Each recording is cut into this many consecutive blocks; blocks VAL_BLOCKS / TEST_BLOCKS are held out, so the
#: held-out frames cover every distance yet are not neighbours of training frames.
N_BLOCKS = 10
VAL_BLOCKS = (3, 8)
TEST_BLOCKS = (1, 6)


def load_observations(path: Path | str, frame: RunwayFrame) -> FrameSets:
    """Read an observations CSV into frame-sets (camera slots = the camera ids it contains, sorted)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: observations CSV not found")
    try:
        table = pd.read_csv(path, dtype={"camera_id": str, "scenario_id": str})
    except (ValueError, pd.errors.ParserError) as exc:
        raise DataError(f"{path}: not a readable CSV ({exc})") from None
    missing = [c for c in OBSERVATION_COLUMNS if c not in table.columns]
    if missing:
        raise DataError(f"{path}: missing columns {missing}; needs {list(OBSERVATION_COLUMNS)} (scenario_id optional)")
    if table.empty:
        raise DataError(f"{path}: no rows")
    if "scenario_id" not in table.columns:
        table["scenario_id"] = "obs"
    table["scenario_id"] = table["scenario_id"].fillna("obs").astype(str)
    values = table[list(BOX_FIELDS)].to_numpy(dtype=np.float64)
    detected = np.isfinite(values).all(axis=1)
    partial = np.isfinite(values).any(axis=1) & ~detected
    if partial.any():
        raise DataError(f"{path}: row {int(np.flatnonzero(partial)[0]) + 2}: give all of x_px..h_px or none")
    if (values[detected, 2:] <= 0).any():
        raise DataError(f"{path}: w_px and h_px must be > 0 in detected rows")
    truth_values = table[["lat_deg", "lon_deg", "h_ell_m"]].to_numpy(dtype=np.float64)
    if not np.isfinite(truth_values).all():
        raise DataError(f"{path}: lat_deg, lon_deg, h_ell_m must be given on every row")
    keys = table[["scenario_id", "frame"]].drop_duplicates().sort_values(["scenario_id", "frame"], kind="stable")
    truth = table.drop_duplicates(["scenario_id", "frame"]).set_index(["scenario_id", "frame"]).loc[
        pd.MultiIndex.from_frame(keys)
    ]
    slots = pivot_boxes(table.assign(detected=detected.astype(np.int64)), keys, sorted(table["camera_id"].unique()), str(path))
    lat, lon, h = (truth[c].to_numpy(dtype=np.float64) for c in ("lat_deg", "lon_deg", "h_ell_m"))
    along, cross, up = frame.geodetic_to_runway(lat, lon, h)
    return FrameSets.from_pivot(
        keys, slots, np.stack([along, cross, up], axis=1), np.stack([lat, lon, h], axis=1),
        np.asarray(frame.distance_to_touchdown_nm(along)),
    )


def block_roles(frames: FrameSets) -> np.ndarray:
    """'train' / 'val' / 'test' per row: each scenario's frames (in order) cut into N_BLOCKS consecutive blocks."""
    roles = np.full(len(frames), "train", dtype=object)
    for scenario in np.unique(frames.scenario_id):
        rows = np.flatnonzero(frames.scenario_id == scenario)
        rows = rows[np.argsort(frames.frame[rows], kind="stable")]
        block = (np.arange(len(rows)) * N_BLOCKS) // max(1, len(rows))
        roles[rows[np.isin(block, VAL_BLOCKS)]] = "val"
        roles[rows[np.isin(block, TEST_BLOCKS)]] = "test"
    return roles
