"""Box-level datasets: the scenario grid flown, observed by every camera, noised, and written as the dataset
directory through towerkit.data (schema, fixed formats, manifest last: docs/DATASET.md); a camera added later is
observed from the stored truth.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from towerkit import __version__
from towerkit.camera import CameraModel
from towerkit.data import (
    MIXED_FLEET,
    BOX_COLUMNS,
    BOX_FIELDS,
    SCENARIO_COLUMNS,
    TRUE_BOX_FIELDS,
    TRUTH_COLUMNS,
    Dataset,
    load_dataset,
    quantise_values,
    write_dataset,
)
from towerkit.descriptors import Airport, Camera, descriptor_sha256
from towerkit.errors import DataError
from towerkit.sim.flight.aircraft import KNOTS_PER_MPS, aircraft_type
from towerkit.sim.flight.fleet import FleetMix
from towerkit.detect.fitted_errors import FittedErrors, FittedNoise
from towerkit.detect.noise import DetectorNoise, NoiseConfig
from towerkit.sim.observation.observe import observe_boxes
from towerkit.sim.flight.scenarios import PAPER_TIMES_OF_DAY, ScenarioSpec, noise_rng, scenario_grid, trajectory_rng, valid_time_of_day
from towerkit.sim.flight.trajectory import TRAJECTORY_FIELDS, ApproachConfig, ApproachParameters, Trajectory, fly_approach

Progress = Callable[[int, int, str], None]


class DatasetConfig(BaseModel):
    """What a dataset holds: the scenario grid, how each approach is flown, and the detector noise model."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    n_scenarios: Annotated[int, Field(ge=1, le=10000)] = 25
    seed: Annotated[int, Field(ge=0)] = 0
    times_of_day: tuple[str, ...] = PAPER_TIMES_OF_DAY
    test_per_time_of_day: Annotated[int, Field(ge=0)] = 1
    approach: ApproachConfig = ApproachConfig()
    noise: NoiseConfig = NoiseConfig()
    max_seconds: Annotated[float, Field(gt=0.0)] | None = None
    #: Aircraft types drawn per scenario (None: every scenario flies `approach.aircraft`).
    fleet: FleetMix | None = None
    #: With a fleet: fly every scenario once per type of the mix instead of drawing one (a balanced training set:
    #: 17 training approaches drawn from six types leave some types with one or none). Ids become "<id>-<type>".
    fleet_every_type: bool = False
    #: Draw the boxes from a detector error model fitted on rendered frames (towerkit.detect.fitted_errors,
    #: `towerkit simulate --detector-errors FILE`) instead of `noise` (which still fills the cells without data).
    detector_errors: FittedErrors | None = None

    def scenario_aircraft(self, scenario_seed: int) -> str:
        """The type code the scenario with this seed flies (drawn from the fleet, or the approach's)."""
        if self.fleet is None:
            return aircraft_type(self.approach.aircraft).code
        return self.fleet.draw(scenario_seed)

    def flights(self, specs: Sequence[ScenarioSpec]) -> list[tuple[ScenarioSpec, str]]:
        """(scenario, type code) of every approach to fly: one per scenario, or one per scenario and type."""
        if self.fleet is None or not self.fleet_every_type:
            return [(spec, self.scenario_aircraft(spec.seed)) for spec in specs]
        return [(replace(spec, scenario_id=f"{spec.scenario_id}-{code.lower()}"), code)
                for spec in specs for code in self.fleet.codes]

    @field_validator("times_of_day")
    @classmethod
    def _times(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        if not value or not all(valid_time_of_day(t) for t in value):
            raise ValueError(f"times_of_day must be a non-empty list of HH:MM local times (got {list(value)})")
        return value

    @model_validator(mode="after")
    def _one_row_per_frame(self) -> "DatasetConfig":
        if self.noise.false_positives_per_frame > 0.0:
            raise ValueError("boxes.csv holds one box per frame and camera: false_positives_per_frame must be 0")
        return self


@dataclass(frozen=True)
class DatasetSummary:
    """What generate_dataset wrote."""

    out_dir: Path
    n_scenarios: int
    truth_rows: int
    boxes_rows: int
    visible: dict[str, int]
    detected: dict[str, int]
    seconds: float


def quantise(trajectory: Trajectory) -> Trajectory:
    """The trajectory exactly as truth.csv stores it (each value through its column's fixed decimal format).

    Boxes are projected from this, so the stored truth reproduces the stored boxes exactly, and a camera added later
    from truth.csv (observe_new_camera) sees what generate_dataset would have seen.
    """
    columns = {name: quantise_values(getattr(trajectory, name), int(TRUTH_COLUMNS[name])) for name in TRAJECTORY_FIELDS}
    columns["t_s"] = trajectory.t_s  # t_s is frame / fps (written to 4 decimals; readers rebuild it from frame)
    return Trajectory.from_columns(columns)


def simulate_scenario(
    airport: Airport, runway: str, spec: ScenarioSpec, config: DatasetConfig, aircraft: str | None = None
) -> tuple[Trajectory, ApproachParameters]:
    """The (quantised, possibly truncated) trajectory of one scenario of the grid, and its per-approach draws;
    `aircraft`: the type flown (default: the config's for this scenario)."""
    approach = config.approach
    if config.fleet is not None or aircraft is not None:
        approach = approach.model_copy(update={"aircraft": aircraft or config.scenario_aircraft(spec.seed)})
    trajectory, parameters = fly_approach(airport, runway, approach, trajectory_rng(spec.seed))
    if config.max_seconds is not None:
        # The first max_seconds: samples with t_s < max_seconds (as the renderer counts frames), at least one.
        trajectory = trajectory.slice(stop=max(1, int(math.floor(config.max_seconds * config.approach.fps + 1e-9))))
    return quantise(trajectory), parameters


def _camera_rows(
    trajectory: Trajectory, models: Sequence[CameraModel], noise: "DetectorNoise | FittedNoise", aircraft_code: str, seed: int,
    extra_seed: int | None = None,
) -> dict[str, np.ndarray]:
    """Box columns (N x C rows, frame-major, cameras in the given order) of one scenario."""
    aircraft = aircraft_type(aircraft_code)
    n, c = len(trajectory), len(models)
    truth_boxes = np.empty((n, c, 4))
    boxes = np.empty((n, c, 4))
    visible = np.empty((n, c), dtype=bool)
    detected = np.empty((n, c), dtype=bool)
    for j, model in enumerate(models):
        xywh, seen = observe_boxes(trajectory, model, aircraft)
        hit, noisy = noise.observe(xywh, seen, model.image_size_px, noise_rng(seed, model.id, extra_seed))
        truth_boxes[:, j], visible[:, j], detected[:, j], boxes[:, j] = xywh, seen, hit, noisy
    columns = {
        "frame": np.repeat(np.arange(n), c),
        "camera_id": np.tile(np.array([m.id for m in models], dtype=object), n),
        "visible": visible.reshape(-1).astype(np.int64),
        "detected": detected.reshape(-1).astype(np.int64),
    }
    for k, name in enumerate(TRUE_BOX_FIELDS):
        columns[name] = truth_boxes[:, :, k].reshape(-1)
    for k, name in enumerate(BOX_FIELDS):
        columns[name] = boxes[:, :, k].reshape(-1)
    return columns


def _concat(parts: list[dict[str, np.ndarray]], names: Sequence[str]) -> dict[str, np.ndarray]:
    return {name: np.concatenate([p[name] for p in parts]) if parts else np.zeros(0) for name in names}


def _manifest(airport: Airport, runway: str, cameras: Sequence[Camera], config: DatasetConfig) -> dict:
    """The manifest's fields (towerkit.data.write_dataset adds schema_version and the row counts)."""
    return {
        "towerkit_version": __version__,
        "airport": airport.icao,
        "runway": runway,
        # one type, or MIXED_FLEET when each scenario draws its own (scenarios.csv aircraft_type says which)
        "aircraft_type": aircraft_type(config.approach.aircraft).code if config.fleet is None else MIXED_FLEET,
        "fleet": None if config.fleet is None else config.fleet.types,
        "fps": config.approach.fps,
        "seed": config.seed,
        "n_scenarios": config.n_scenarios,
        "times_of_day": list(config.times_of_day),
        "max_seconds": config.max_seconds,
        "noise_model": {"name": "DetectorNoise", "config": config.noise.model_dump(mode="json")},
        # what made the boxes (towerkit.bundle.training_boxes): the noise model, or a fitted detector error model
        "boxes": {"source": "simulated", "noise_model": {"name": "DetectorNoise",
                                                         "config": config.noise.model_dump(mode="json")}}
        if config.detector_errors is None else {
            "source": "detector error model", "detector": config.detector_errors.detector,
            "fitted_on": config.detector_errors.source, "model": config.detector_errors.model_dump(mode="json")},
        "approach": config.approach.model_dump(mode="json"),
        "box_convention": "centre x_px, y_px and size w_px, h_px of the tight box of the projected convex-hull "
        "vertices of the aircraft mesh, full-frame pixels, pixel (0, 0) = centre of the top-left pixel",
        "cameras": [
            {"id": c.id, "sha256": descriptor_sha256(c), "width_px": c.intrinsics.width_px, "height_px": c.intrinsics.height_px}
            for c in cameras
        ],
    }


def _check_cameras(airport: Airport, runway: str, cameras: Sequence[Camera]) -> list[Camera]:
    airport.runway(runway)
    if not cameras:
        raise DataError(f"no cameras given for {airport.icao} {runway}; a dataset needs at least one")
    ids = [c.id for c in cameras]
    if len(set(ids)) != len(ids):
        raise DataError(f"camera ids repeat: {ids}")
    wrong = [c.id for c in cameras if c.airport != airport.icao]
    if wrong:
        raise DataError(f"cameras {wrong} belong to another airport than {airport.icao}")
    return sorted(cameras, key=lambda c: c.id)


def generate_dataset(
    airport: Airport,
    runway: str,
    cameras: Sequence[Camera],
    config: DatasetConfig,
    out_dir: Path,
    progress: Progress | None = None,
    scenarios: Sequence[ScenarioSpec] | None = None,
) -> DatasetSummary:
    """Fly, observe and write the dataset directory; `progress(done, total, scenario_id)` after each scenario.

    `scenarios` (default: the config's grid) flies only these, with their ids, splits and seeds: the out-of-distribution
    datasets re-fly a dataset's test scenarios with another approach (towerkit.workflows.ood).

    Samples are taken at `config.approach.fps`: normally the cameras' frame rate (then frame k is video frame k, and
    `towerkit simulate` sets it so); a lower rate gives a sub-sampled box-level dataset (fast tests), which the
    renderer refuses to turn into video.
    """
    started = time.perf_counter()
    cameras = _check_cameras(airport, runway, cameras)
    models = [CameraModel.from_descriptor(c, airport) for c in cameras]
    noise = DetectorNoise(config.noise)
    specs = list(scenarios) if scenarios is not None else scenario_grid(
        config.n_scenarios, config.seed, config.times_of_day, config.test_per_time_of_day)
    out_dir = Path(out_dir)

    scenario_rows: list[dict[str, object]] = []
    truth_parts: list[dict[str, np.ndarray]] = []
    box_parts: list[dict[str, np.ndarray]] = []
    flights = config.flights(specs)
    for done, (spec, code) in enumerate(flights, start=1):
        trajectory, parameters = simulate_scenario(airport, runway, spec, config, code)
        n = len(trajectory)
        truth_parts.append({"scenario_id": np.full(n, spec.scenario_id, dtype=object), "frame": np.arange(n), **trajectory.columns()})
        drawn = noise if config.detector_errors is None else config.detector_errors.noise_for(spec.time_of_day, config.noise)
        rows = _camera_rows(trajectory, models, drawn, code, spec.seed)
        rows["scenario_id"] = np.full(n * len(models), spec.scenario_id, dtype=object)
        box_parts.append(rows)
        scenario_rows.append({
            "scenario_id": spec.scenario_id, "split": spec.split, "time_of_day": spec.time_of_day, "aircraft_type": code,
            "seed": spec.seed, "start_cross_m": float(trajectory.cross_m[0]), "start_up_m": float(trajectory.up_m[0]),
            "start_speed_kt": float(trajectory.gs_mps[0] * KNOTS_PER_MPS), **parameters.record(), "n_samples": n,
        })
        if progress is not None:
            progress(done, len(flights), spec.scenario_id)

    truth = _concat(truth_parts, list(TRUTH_COLUMNS))
    boxes = _concat(box_parts, list(BOX_COLUMNS))
    table = {name: np.array([row[name] for row in scenario_rows], dtype=object) for name in SCENARIO_COLUMNS}
    manifest = _manifest(airport, runway, cameras, config)
    manifest["n_scenarios"] = len(flights)
    counts = write_dataset(out_dir, manifest, table, truth, boxes)
    ids = np.asarray(boxes["camera_id"], dtype=object)
    return DatasetSummary(
        out_dir=out_dir,
        n_scenarios=len(scenario_rows),
        truth_rows=counts["truth"],
        boxes_rows=counts["boxes"],
        visible={c.id: int(boxes["visible"][ids == c.id].sum()) for c in cameras},
        detected={c.id: int(boxes["detected"][ids == c.id].sum()) for c in cameras},
        seconds=time.perf_counter() - started,
    )


def stored_trajectory(dataset: Dataset, scenario_id: str) -> Trajectory:
    """The stored truth of one scenario as a Trajectory: exactly what its boxes were projected from, with
    t_s = frame / fps."""
    rows = dataset.truth[dataset.truth["scenario_id"] == scenario_id]
    if rows.empty:
        raise DataError(f"{dataset.root}: no scenario {scenario_id!r} (has {', '.join(dataset.scenario_ids())})")
    columns = {name: rows[name].to_numpy() for name in TRAJECTORY_FIELDS}
    columns["t_s"] = rows["frame"].to_numpy() / dataset.fps
    return Trajectory.from_columns(columns)


def observe_new_camera(
    dataset: Dataset | Path, camera: Camera, airport: Airport, seed: int | None = None
) -> pd.DataFrame:
    """Boxes (boxes.csv columns, one row per truth row) of a camera that is not in the dataset, from the stored truth.

    With seed None the camera's noise streams are those generate_dataset would have used for it and the truth is the
    same (truth.csv stores exactly what was projected), so the result equals the rows generate_dataset would have
    written for this camera; an integer seed draws independent noise instead.
    """
    dataset = dataset if isinstance(dataset, Dataset) else load_dataset(dataset)
    manifest = dataset.manifest
    if camera.airport != manifest["airport"] or airport.icao != manifest["airport"]:
        raise DataError(
            f"{dataset.root}: dataset is for airport {manifest['airport']}; got camera {camera.id} at {camera.airport} "
            f"and airport {airport.icao}"
        )
    if camera.id in dataset.camera_ids:
        raise DataError(f"{dataset.root}: camera {camera.id} is already in the dataset (has {list(dataset.camera_ids)}); use its rows")
    model = CameraModel.from_descriptor(camera, airport)
    noise = DetectorNoise(NoiseConfig.model_validate(manifest["noise_model"]["config"]))
    seeds = dataset.scenarios.set_index("scenario_id")["seed"]
    parts = []
    for scenario_id in dataset.scenario_ids():
        rows = _camera_rows(stored_trajectory(dataset, scenario_id), [model], noise, dataset.aircraft_of(scenario_id),
                            int(seeds[scenario_id]), seed)
        rows["scenario_id"] = np.full(len(rows["frame"]), scenario_id, dtype=object)
        parts.append(rows)
    columns = _concat(parts, list(BOX_COLUMNS))
    table = pd.DataFrame({name: columns[name] for name in BOX_COLUMNS})
    for name in ("scenario_id", "camera_id"):
        table[name] = table[name].astype(str)
    return table
