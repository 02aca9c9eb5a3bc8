"""Small datasets for the model/train tests, made by the real simulator at a low frame rate, and helpers around them
(a moved camera descriptor, an observations CSV cut from a dataset)."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

REPO = Path(__file__).resolve().parents[1]


def _registry():
    from towerkit.descriptors import Registry

    return Registry.from_root(REPO)


def camera_with(camera_id: str, base_id: str = "wsss-cam1", **pose: float):
    """A validated new camera descriptor: `base_id` with a new id and position (lat_deg, lon_deg, height_m) or
    orientation (azimuth_deg, elevation_deg, roll_deg) changes."""
    from towerkit.descriptors import Camera

    data = _registry().camera(base_id).model_dump(mode="json")
    data["id"] = camera_id
    for key, value in pose.items():
        data["position" if key in ("lat_deg", "lon_deg", "height_m") else "orientation"][key] = value
    return Camera.model_validate(data)


def write_dataset(
    root: Path,
    n_scenarios: int = 6,
    fps: float = 0.5,
    seed: int = 0,
    extra_cameras: tuple = (),
    times_of_day: tuple[str, ...] = ("06:00", "12:00"),
) -> Path:
    """A small dataset from the real simulator (towerkit.sim.observation.dataset.generate_dataset) at a low frame rate:
    full 10 NM approaches, the two WSSS cameras (plus `extra_cameras`), the benchmark noise model. With the default
    two times of day and 6 scenarios it has 4 train and 2 test scenarios."""
    from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset
    from towerkit.sim.flight.trajectory import ApproachConfig

    registry = _registry()
    cameras = [registry.camera("wsss-cam1"), registry.camera("wsss-cam2"), *extra_cameras]
    config = DatasetConfig(n_scenarios=n_scenarios, seed=seed, times_of_day=times_of_day, approach=ApproachConfig(fps=fps))
    generate_dataset(registry.airport("WSSS"), "02L", cameras, config, root)
    return root


def observations_csv(dataset_root: Path, path: Path, camera_ids: tuple[str, ...]) -> Path:
    """Recorded-detections CSV (add-camera `--observations` format) made from a dataset's rows for `camera_ids`."""
    truth = pd.read_csv(dataset_root / "truth.csv", dtype={"scenario_id": str})
    boxes = pd.read_csv(dataset_root / "boxes.csv", dtype={"scenario_id": str})
    rows = boxes[boxes["camera_id"].isin(camera_ids)].merge(truth, on=["scenario_id", "frame"])
    table = rows[["scenario_id", "frame", "t_s", "camera_id", "x_px", "y_px", "w_px", "h_px", "lat_deg", "lon_deg", "h_ell_m"]]
    table.to_csv(path, index=False)
    return path


def dataset_is_plausible(root: Path) -> bool:
    """Cheap sanity check used by the fixture's own test."""
    boxes = pd.read_csv(root / "boxes.csv")
    return bool(boxes["detected"].mean() > 0.5 and math.isfinite(boxes.loc[boxes["detected"] == 1, "w_px"].mean()))
