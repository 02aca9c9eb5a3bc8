"""Read the dataset directory of docs/ARCHITECTURE.md into frame-sets: one row per (scenario, frame), one slot per
camera (sorted ids), boxes only from detected rows (truth columns are labels, never inputs).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from towerkit.errors import DataError

BOX_FIELDS = ("x_px", "y_px", "w_px", "h_px")


@dataclass(frozen=True)
class FrameSets:
    """Parallel arrays over S frame-sets and N camera slots (`camera_ids`, sorted). Read-only by convention.

    boxes_px (S, N, 4) float32, NaN where the camera did not detect; detected (S, N) bool;
    runway_m (S, 3) float64 (along, cross, up); geodetic (S, 3) float64 (lat_deg, lon_deg, h_ell_m);
    dtt_nm (S,); scenario_id (S,) str; frame (S,) int64.
    """

    camera_ids: tuple[str, ...]
    scenario_id: np.ndarray
    frame: np.ndarray
    boxes_px: np.ndarray
    detected: np.ndarray
    runway_m: np.ndarray
    geodetic: np.ndarray
    dtt_nm: np.ndarray

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    def take(self, index: np.ndarray) -> "FrameSets":
        """Rows by integer index or boolean mask (copies)."""
        return FrameSets(
            self.camera_ids, self.scenario_id[index], self.frame[index], self.boxes_px[index], self.detected[index],
            self.runway_m[index], self.geodetic[index], self.dtt_nm[index],
        )

    def of_scenarios(self, scenario_ids: Sequence[str]) -> "FrameSets":
        return self.take(np.isin(self.scenario_id, np.asarray(list(scenario_ids), dtype=str)))

    def with_any_detection(self) -> "FrameSets":
        """Only frame-sets that at least one camera detected (the paper trains and evaluates on those)."""
        return self.take(self.detected.any(axis=1))

    def select_cameras(self, camera_ids: Sequence[str]) -> "FrameSets":
        """Re-slot onto `camera_ids` (sorted); ids this data lacks become all-missing slots."""
        ids = tuple(sorted(camera_ids))
        boxes = np.full((len(self), len(ids), 4), np.nan, dtype=np.float32)
        detected = np.zeros((len(self), len(ids)), dtype=bool)
        for j, camera_id in enumerate(ids):
            if camera_id in self.camera_ids:
                i = self.camera_ids.index(camera_id)
                boxes[:, j] = self.boxes_px[:, i]
                detected[:, j] = self.detected[:, i]
        return FrameSets(ids, self.scenario_id, self.frame, boxes, detected, self.runway_m, self.geodetic, self.dtt_nm)


@dataclass(frozen=True)
class Dataset:
    """A loaded dataset directory: its manifest, scenario table and frame-sets."""

    root: Path
    manifest: dict
    scenarios: pd.DataFrame
    frames: FrameSets
    camera_sizes: dict[str, tuple[int, int]] = field(default_factory=dict)

    def select_cameras(self, camera_ids: Sequence[str]) -> "Dataset":
        """The same dataset restricted to some of its cameras (e.g. train without one, add it later)."""
        unknown = sorted(set(camera_ids) - set(self.camera_sizes))
        if unknown:
            raise DataError(f"{self.root}: no cameras {unknown} (has {sorted(self.camera_sizes)})")
        keep = set(camera_ids)
        manifest = {**self.manifest, "cameras": [c for c in self.manifest.get("cameras", []) if str(c["id"]) in keep]}
        sizes = {k: v for k, v in self.camera_sizes.items() if k in keep}
        return Dataset(self.root, manifest, self.scenarios, self.frames.select_cameras(sorted(keep)), sizes)

    def scenario_ids(self, split: str) -> list[str]:
        return sorted(self.scenarios.loc[self.scenarios["split"] == split, "scenario_id"].astype(str))

    @property
    def camera_sha256(self) -> dict[str, str]:
        return {str(c["id"]): str(c.get("sha256", "")) for c in self.manifest.get("cameras", [])}

    def summary(self) -> dict:
        """Small JSON-able description for a checkpoint's config.json."""
        return {
            "root": str(self.root),
            "schema_version": self.manifest.get("schema_version"),
            "seed": self.manifest.get("seed"),
            "aircraft_type": self.manifest.get("aircraft_type"),
            "n_scenarios": int(len(self.scenarios)),
            "n_frame_sets": len(self.frames),
            "cameras": list(self.frames.camera_ids),
        }


def pivot_boxes(boxes: pd.DataFrame, keys: pd.DataFrame, camera_ids: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Long boxes table -> (S, N, 4) boxes and (S, N) detected, aligned with `keys` rows (scenario_id, frame)."""
    index = pd.MultiIndex.from_frame(keys[["scenario_id", "frame"]])
    n = len(keys)
    out_boxes = np.full((n, len(camera_ids), 4), np.nan, dtype=np.float32)
    out_detected = np.zeros((n, len(camera_ids)), dtype=bool)
    for j, camera_id in enumerate(camera_ids):
        rows = boxes[(boxes["camera_id"] == camera_id) & (boxes["detected"] == 1)]
        if rows.empty:
            continue
        position = index.get_indexer(pd.MultiIndex.from_frame(rows[["scenario_id", "frame"]]))
        if (position < 0).any():
            bad = rows.iloc[int(np.flatnonzero(position < 0)[0])]
            raise DataError(f"boxes.csv: row for scenario {bad['scenario_id']} frame {bad['frame']} has no truth.csv row")
        values = rows[list(BOX_FIELDS)].to_numpy(dtype=np.float64)
        if not np.isfinite(values).all() or (values[:, 2:] <= 0).any():
            raise DataError(f"boxes.csv: camera {camera_id}: detected rows need finite x..h and w_px, h_px > 0")
        out_boxes[position, j] = values
        out_detected[position, j] = True
    return out_boxes, out_detected


def dataset_from_tables(
    root: Path, manifest: dict, scenarios: pd.DataFrame, truth: pd.DataFrame, boxes: pd.DataFrame
) -> Dataset:
    """Pivot validated dataset tables (docs/ARCHITECTURE.md) into frame-sets, one slot per manifest camera."""
    sizes = {}
    for camera in manifest["cameras"]:
        try:
            sizes[str(camera["id"])] = (int(camera["width_px"]), int(camera["height_px"]))
        except (KeyError, TypeError, ValueError):
            raise DataError(f"{root / 'manifest.json'}: each camera needs id, width_px, height_px (got {camera})") from None
    truth = truth.assign(scenario_id=truth["scenario_id"].astype(str))
    truth = truth.sort_values(["scenario_id", "frame"], kind="stable").reset_index(drop=True)
    boxes = boxes.assign(scenario_id=boxes["scenario_id"].astype(str), camera_id=boxes["camera_id"].astype(str))
    camera_ids = tuple(sorted(sizes))
    box_array, detected = pivot_boxes(boxes, truth, camera_ids)
    frames = FrameSets(
        camera_ids=camera_ids,
        scenario_id=truth["scenario_id"].to_numpy(dtype=str),
        frame=truth["frame"].to_numpy(dtype=np.int64),
        boxes_px=box_array,
        detected=detected,
        runway_m=truth[["along_m", "cross_m", "up_m"]].to_numpy(dtype=np.float64),
        geodetic=truth[["lat_deg", "lon_deg", "h_ell_m"]].to_numpy(dtype=np.float64),
        dtt_nm=truth["dtt_nm"].to_numpy(dtype=np.float64),
    )
    scenarios = scenarios.assign(scenario_id=scenarios["scenario_id"].astype(str))
    return Dataset(root=Path(root), manifest=manifest, scenarios=scenarios, frames=frames, camera_sizes=sizes)


def load_dataset(root: Path | str) -> Dataset:
    """Load a dataset directory, validated by the simulator's reader (one schema: towerkit.sim.dataset_schema),
    then pivoted into frame-sets. Raises DataError naming the file and the rule that failed."""
    from towerkit.sim.dataset import load_dataset as load_tables

    tables = load_tables(Path(root))
    return dataset_from_tables(tables.root, tables.manifest, tables.scenarios, tables.truth, tables.boxes)
