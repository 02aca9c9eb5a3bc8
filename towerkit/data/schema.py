"""The dataset directory's schema (docs/DATASET.md): columns, their write formats, and the checks
`towerkit.data.load_dataset` runs, each failing with one DataError line that names the file, the rule and what was
found. The simulator writes with these formats (towerkit.data.write_dataset); everything else reads through them."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from towerkit.data.tables import ColumnFormat
from towerkit.errors import DataError

SCHEMA_VERSION = 1
FILES = ("manifest.json", "scenarios.csv", "truth.csv", "boxes.csv")

SCENARIO_COLUMNS: dict[str, ColumnFormat] = {
    "scenario_id": "str", "split": "str", "time_of_day": "str", "aircraft_type": "str", "seed": "int",
    "start_cross_m": 4, "start_up_m": 4, "start_speed_kt": 4,
    "family": "str", "lateral_fte_m": 4, "vertical_fte_m": 4, "headwind_kt": 4, "crosswind_kt": 4, "n_samples": "int",
}
TRUTH_COLUMNS: dict[str, ColumnFormat] = {
    "scenario_id": "str", "frame": "int", "t_s": 4, "lat_deg": 9, "lon_deg": 9, "h_ell_m": 4, "h_msl_m": 4,
    "along_m": 4, "cross_m": 4, "up_m": 4, "dtt_nm": 6, "gs_mps": 4, "track_deg": 6,
    "heading_deg": 6, "pitch_deg": 6, "bank_deg": 6,
}
BOX_COLUMNS: dict[str, ColumnFormat] = {
    "scenario_id": "str", "frame": "int", "camera_id": "str", "visible": "int",
    "true_x_px": 4, "true_y_px": 4, "true_w_px": 4, "true_h_px": 4,
    "detected": "int", "x_px": 4, "y_px": 4, "w_px": 4, "h_px": 4,
}
# Floats must parse correctly rounded (the floats written are the floats read): pandas >= 3 does by default,
# older pandas needs the round-trip parser (deprecated in 3).
_EXACT_FLOATS: dict[str, str] = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}
TEXT_COLUMNS = {"scenario_id": str, "split": str, "time_of_day": str, "aircraft_type": str, "camera_id": str, "family": str}

Fill = Callable[[pd.DataFrame], object]
#: Columns added to schema version 1 after its first datasets, and what a dataset written before them means by
#: their absence: every approach was an intercept with no flight-technical error and no wind, flown heading = track.
LEGACY_SCENARIO_COLUMNS: dict[str, Fill] = {
    "family": lambda t: "intercept", "lateral_fte_m": lambda t: 0.0, "vertical_fte_m": lambda t: 0.0,
    "headwind_kt": lambda t: 0.0, "crosswind_kt": lambda t: 0.0,
}
LEGACY_TRUTH_COLUMNS: dict[str, Fill] = {"heading_deg": lambda t: t["track_deg"]}


def read_table(path: Path, columns: dict[str, ColumnFormat], legacy: Mapping[str, Fill] | None = None) -> pd.DataFrame:
    """Read one CSV of the dataset and check it has exactly the schema's columns, in order. A file that lacks only
    some `legacy` columns (written before they existed) is accepted and gets them filled in by their rule."""
    if not path.is_file():
        raise DataError(f"{path}: missing; a dataset directory holds {', '.join(FILES)} (written by `towerkit simulate`)")
    try:
        table = pd.read_csv(
            path,
            dtype={k: v for k, v in TEXT_COLUMNS.items() if k in columns},
            keep_default_na=False,
            na_values={k: [""] for k, fmt in columns.items() if fmt not in ("str", "int")},
            **_EXACT_FLOATS,
        )
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise DataError(f"{path}: not a readable CSV ({str(exc).splitlines()[0]})") from None
    expected = list(columns)
    absent = [c for c in (legacy or {}) if c not in table.columns]
    if absent and list(table.columns) == [c for c in expected if c not in absent]:
        for name in absent:
            table[name] = legacy[name](table)  # type: ignore[index]
        table = table[expected]
    if list(table.columns) != expected:
        missing = [c for c in expected if c not in table.columns]
        extra = [c for c in table.columns if c not in expected]
        raise DataError(f"{path}: columns must be {expected} (missing {missing}, unexpected {extra})")
    for name, fmt in columns.items():
        if fmt == "int" and not pd.api.types.is_integer_dtype(table[name]):
            raise DataError(f"{path}: column {name} must hold integers in every row")
        if fmt not in ("str", "int") and not pd.api.types.is_float_dtype(table[name]) and not pd.api.types.is_integer_dtype(table[name]):
            raise DataError(f"{path}: column {name} must hold numbers (or be empty)")
    return table


def check_flags(table: pd.DataFrame, path: Path, names: tuple[str, ...]) -> None:
    for name in names:
        bad = ~table[name].isin((0, 1))
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise DataError(f"{path}: row {row + 2}: {name} must be 0 or 1 (got {table[name].iloc[row]!r})")


def check_manifest(manifest: object, path: Path) -> dict:
    """The manifest is an object of the current schema with the fields the loader uses."""
    if not isinstance(manifest, dict):
        raise DataError(f"{path}: expected a JSON object")
    version = manifest.get("schema_version")
    if version != SCHEMA_VERSION:
        raise DataError(f"{path}: schema_version must be {SCHEMA_VERSION} (got {version!r}); regenerate it with `towerkit simulate`")
    required = ("airport", "runway", "aircraft_type", "fps", "seed", "cameras", "n_scenarios", "rows", "noise_model")
    missing = [key for key in required if key not in manifest]
    if missing:
        raise DataError(f"{path}: missing fields {missing}")
    cameras = manifest["cameras"]
    if not isinstance(cameras, list) or not all(isinstance(c, dict) and "id" in c for c in cameras):
        raise DataError(f"{path}: cameras must be a list of objects with an id")
    for camera in cameras:
        if not all(isinstance(camera.get(k), int) and camera[k] > 0 for k in ("width_px", "height_px")):
            raise DataError(f"{path}: camera {camera['id']}: width_px and height_px must be positive integers (got {camera})")
    ids = [str(c["id"]) for c in cameras]
    if len(set(ids)) != len(ids):
        raise DataError(f"{path}: camera ids repeat ({ids})")
    return manifest


def check_consistency(manifest: dict, scenarios: pd.DataFrame, truth: pd.DataFrame, boxes: pd.DataFrame, root: Path) -> None:
    """Cross-file rules: row counts, scenario ids, contiguous frames, one box row per truth row and camera."""
    rows = manifest["rows"]
    for name, table in (("scenarios", scenarios), ("truth", truth), ("boxes", boxes)):
        if int(rows.get(name, -1)) != len(table):
            raise DataError(f"{root / (name + '.csv')}: has {len(table)} rows, manifest.json says {rows.get(name)}")
    if scenarios["scenario_id"].duplicated().any():
        raise DataError(f"{root / 'scenarios.csv'}: scenario_id values repeat")
    bad_split = ~scenarios["split"].isin(("train", "test"))
    if bad_split.any():
        raise DataError(f"{root / 'scenarios.csv'}: split must be train or test (got {scenarios['split'][bad_split].iloc[0]!r})")
    counts = truth.groupby("scenario_id", sort=False).size()
    expected = scenarios.set_index("scenario_id")["n_samples"]
    unknown = sorted(set(counts.index) - set(expected.index))
    if unknown:
        raise DataError(f"{root / 'truth.csv'}: scenario ids {unknown[:3]} are not in scenarios.csv")
    mismatch = [s for s, n in expected.items() if int(counts.get(s, 0)) != int(n)]
    if mismatch:
        s = mismatch[0]
        raise DataError(f"{root / 'truth.csv'}: scenario {s} has {int(counts.get(s, 0))} rows, scenarios.csv n_samples says {int(expected[s])}")
    frame_ok = truth.groupby("scenario_id", sort=False)["frame"].apply(lambda f: np.array_equal(f.to_numpy(), np.arange(len(f))))
    if not frame_ok.all():
        raise DataError(f"{root / 'truth.csv'}: scenario {frame_ok.index[~frame_ok.to_numpy()][0]}: frames must run 0, 1, 2, ... in order")
    camera_ids = [str(c["id"]) for c in manifest["cameras"]]
    unknown_cameras = sorted(set(boxes["camera_id"]) - set(camera_ids))
    if unknown_cameras:
        raise DataError(f"{root / 'boxes.csv'}: camera ids {unknown_cameras} are not in manifest.json (has {camera_ids})")
    if len(boxes) != len(truth) * len(camera_ids):
        raise DataError(f"{root / 'boxes.csv'}: expected one row per truth row and camera ({len(truth)} x {len(camera_ids)}), got {len(boxes)}")
    check_flags(boxes, root / "boxes.csv", ("visible", "detected"))
    detected = boxes["detected"].to_numpy() == 1
    values = boxes.loc[detected, ["x_px", "y_px", "w_px", "h_px"]].to_numpy(dtype=np.float64)
    if not np.isfinite(values).all() or (values[:, 2:] <= 0.0).any():
        raise DataError(f"{root / 'boxes.csv'}: detected rows need finite x_px..h_px with w_px, h_px > 0")
    if boxes.loc[~detected, ["x_px", "y_px", "w_px", "h_px"]].notna().any().any():
        raise DataError(f"{root / 'boxes.csv'}: x_px..h_px must be empty where detected = 0")
