"""The dataset directory (docs/DATASET.md): `write_dataset` puts the four files on disk, `load_dataset` reads and
validates them into the one `Dataset` that training, evaluation and add-camera use.

Files are written with the schema's fixed float formats and no timestamps, so the same tables give byte-identical
files. The manifest is removed first and written last: a directory with a manifest is a complete dataset.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import pandas as pd

from towerkit.data.frames import FrameSets, SlotBoxes, pivot_boxes
from towerkit.data.schema import (
    BOX_COLUMNS,
    LEGACY_SCENARIO_COLUMNS,
    LEGACY_TRUTH_COLUMNS,
    SCENARIO_COLUMNS,
    SCHEMA_VERSION,
    TRUTH_COLUMNS,
    check_consistency,
    check_manifest,
    read_table,
)
from towerkit.data.tables import csv_text
from towerkit.errors import DataError
from towerkit.files import write_json_atomic, write_text_atomic

Columns = Mapping[str, np.ndarray | Sequence[object]]
#: The manifest's aircraft_type of a dataset whose scenarios fly a fleet mix (scenarios.csv names each one's type).
MIXED_FLEET = "mixed"


@dataclass(frozen=True, eq=False)
class Dataset:
    """A dataset directory: the manifest and the scenarios, truth and boxes tables as read (pandas), and the
    frame-sets pivoted from them (computed once, on first use).

    Frame-sets are sorted by (scenario_id, frame); camera slots are the manifest's camera ids, sorted.
    """

    root: Path
    manifest: dict
    scenarios: pd.DataFrame
    truth: pd.DataFrame = field(repr=False)
    boxes: pd.DataFrame = field(repr=False)

    @property
    def camera_ids(self) -> tuple[str, ...]:
        return tuple(sorted(str(c["id"]) for c in self.manifest["cameras"]))

    @property
    def camera_sizes(self) -> dict[str, tuple[int, int]]:
        """camera id -> (width_px, height_px)."""
        return {str(c["id"]): (int(c["width_px"]), int(c["height_px"])) for c in self.manifest["cameras"]}

    @property
    def camera_sha256(self) -> dict[str, str]:
        """camera id -> sha256 of the descriptor it was simulated from ('' where not recorded)."""
        return {str(c["id"]): str(c.get("sha256", "")) for c in self.manifest["cameras"]}

    @property
    def fps(self) -> float:
        return float(self.manifest["fps"])

    def aircraft_of(self, scenario_id: str) -> str:
        """The type code one scenario flies: scenarios.csv's aircraft_type, else the manifest's."""
        rows = self.scenarios[self.scenarios["scenario_id"].astype(str) == str(scenario_id)]
        if not rows.empty and "aircraft_type" in rows.columns and str(rows["aircraft_type"].iloc[0]).strip():
            return str(rows["aircraft_type"].iloc[0]).strip()
        code = str(self.manifest["aircraft_type"])
        if code == MIXED_FLEET:
            raise DataError(f"{self.root / 'scenarios.csv'}: scenario {scenario_id!r} has no aircraft_type and the "
                            "dataset flies a mixed fleet")
        return code

    def aircraft_types(self, split: str | None = None) -> dict[str, int]:
        """Type code -> number of scenarios of `split` (None: all) that fly it."""
        counts: dict[str, int] = {}
        for scenario_id in self.scenario_ids(split):
            code = self.aircraft_of(scenario_id)
            counts[code] = counts.get(code, 0) + 1
        return dict(sorted(counts.items()))

    def scenario_ids(self, split: str | None = None) -> list[str]:
        """Scenario ids (sorted) of `split` ('train' / 'test'; None: all)."""
        table = self.scenarios if split is None else self.scenarios[self.scenarios["split"] == split]
        return sorted(str(s) for s in table["scenario_id"])

    @cached_property
    def frame_keys(self) -> pd.DataFrame:
        """truth.csv sorted by (scenario_id, frame): row i is frame-set i."""
        return self.truth.sort_values(["scenario_id", "frame"], kind="stable").reset_index(drop=True)

    @cached_property
    def slots(self) -> SlotBoxes:
        """boxes.csv pivoted onto the frame-sets and camera slots (float64, as read)."""
        return pivot_boxes(self.boxes, self.frame_keys, self.camera_ids, str(self.root / "boxes.csv"))

    @cached_property
    def frames(self) -> FrameSets:
        """The frame-sets training uses (boxes as float32)."""
        keys = self.frame_keys
        return FrameSets.from_pivot(
            keys, self.slots, keys[["along_m", "cross_m", "up_m"]].to_numpy(np.float64),
            keys[["lat_deg", "lon_deg", "h_ell_m"]].to_numpy(np.float64), keys["dtt_nm"].to_numpy(np.float64),
        )

    def select_cameras(self, camera_ids: Sequence[str]) -> "Dataset":
        """The same dataset restricted to some of its cameras (e.g. train without one, add it later)."""
        unknown = sorted(set(camera_ids) - set(self.camera_ids))
        if unknown:
            raise DataError(f"{self.root}: no cameras {unknown} (has {list(self.camera_ids)})")
        keep = set(camera_ids)
        manifest = {**self.manifest, "cameras": [c for c in self.manifest["cameras"] if str(c["id"]) in keep]}
        boxes = self.boxes[self.boxes["camera_id"].isin(keep)].reset_index(drop=True)
        return Dataset(self.root, manifest, self.scenarios, self.truth, boxes)

    def with_camera(self, record: dict, boxes: pd.DataFrame) -> "Dataset":
        """The same dataset plus one camera: its manifest record (id, sha256, width_px, height_px) and its rows of
        boxes.csv (e.g. simulated later from the stored truth)."""
        if str(record["id"]) in self.camera_ids:
            raise DataError(f"{self.root}: camera {record['id']} is already in the dataset (has {list(self.camera_ids)})")
        manifest = {**self.manifest, "cameras": [*self.manifest["cameras"], record]}
        return Dataset(self.root, manifest, self.scenarios, self.truth, pd.concat([self.boxes, boxes], ignore_index=True))

    def summary(self) -> dict:
        """Small JSON-able description for a checkpoint's config.json."""
        return {
            "root": str(self.root),
            "schema_version": self.manifest.get("schema_version"),
            "seed": self.manifest.get("seed"),
            "aircraft_type": self.manifest.get("aircraft_type"),
            "aircraft_types": self.aircraft_types(),
            "n_scenarios": int(len(self.scenarios)),
            "n_frame_sets": len(self.frames),
            "cameras": list(self.frames.camera_ids),
            # what made the boxes the model learns from: the simulator's box-level noise model unless the dataset
            # says a detector made them (towerkit.bundle.training_boxes reads it back to warn at run time)
            "boxes": _boxes_record(self.manifest),
        }


def _boxes_record(manifest: dict) -> dict:
    """The manifest's `boxes` without the fitted model's cells (a run's config keeps what and where, not the table)."""
    boxes = manifest.get("boxes") or {"source": "simulated", "noise_model": manifest.get("noise_model")}
    return {k: v for k, v in boxes.items() if k != "model"}


def load_dataset(root: Path | str) -> Dataset:
    """Read and validate a dataset directory, and pivot its frame-sets (DataError naming the file and the rule on
    any problem)."""
    root = Path(root)
    if not root.is_dir():
        raise DataError(f"{root}: not a directory; make a dataset with `towerkit simulate --out {root}`")
    path = root / "manifest.json"
    if not path.is_file():
        raise DataError(f"{path}: missing; is {root} a complete dataset written by `towerkit simulate`?")
    try:
        manifest = check_manifest(json.loads(path.read_text(encoding="utf-8")), path)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: not valid JSON ({exc})") from None
    scenarios = read_table(root / "scenarios.csv", SCENARIO_COLUMNS, LEGACY_SCENARIO_COLUMNS)
    truth = read_table(root / "truth.csv", TRUTH_COLUMNS, LEGACY_TRUTH_COLUMNS)
    boxes = read_table(root / "boxes.csv", BOX_COLUMNS)
    check_consistency(manifest, scenarios, truth, boxes, root)
    dataset = Dataset(root, manifest, scenarios, truth, boxes)
    dataset.slots  # noqa: B018 - the pivot's checks (every box row has its truth row, once per camera) belong to loading
    return dataset


def write_dataset(out_dir: Path | str, manifest: dict, scenarios: Columns, truth: Columns, boxes: Columns) -> dict[str, int]:
    """Write the dataset directory from column arrays (every schema column, in any order) and the manifest's
    fields (schema_version and rows are added here); returns the row counts. The tables are written first and the
    manifest last, each file atomically."""
    out_dir = Path(out_dir)
    tables = (("scenarios", scenarios, SCENARIO_COLUMNS), ("truth", truth, TRUTH_COLUMNS), ("boxes", boxes, BOX_COLUMNS))
    rows = {name: len(columns["scenario_id"]) for name, columns, _ in tables}
    manifest = check_manifest({**manifest, "schema_version": SCHEMA_VERSION, "rows": rows}, out_dir / "manifest.json")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "manifest.json").unlink(missing_ok=True)
    for name, columns, schema in tables:
        write_text_atomic(out_dir / f"{name}.csv", csv_text({k: (columns[k], fmt) for k, fmt in schema.items()}))
    write_json_atomic(out_dir / "manifest.json", manifest)
    return rows
