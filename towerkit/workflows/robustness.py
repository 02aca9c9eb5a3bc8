"""Robustness conditions that need re-simulation or training (issue 11), for the learned model and the geometric
baseline alike.

- **Descriptor errors**: the cameras' descriptors say the optical axes point `offset` deg off in azimuth and
  elevation (pattern `common` or `opposed`, towerkit.evaluate.robustness), but the cameras look where they truly
  do. The geometric baseline reads the wrong descriptors at test time; the learned model met them earlier, through
  its training data, which towerkit simulates from the descriptors. So a model is trained on a dataset simulated
  from the believed descriptors (same scenarios, trajectories and noise streams as the benchmark's) and both are
  scored on the benchmark's test observations from the true pose.
- **A camera bumped after deployment**: one camera's true axis turns by (azimuth, elevation) deg after training;
  nobody retrains. The test observations of that camera come from the turned pose (a dataset simulated with the
  turned descriptor); the reference model and the geometric baseline with the surveyed (now wrong) descriptor are
  scored on them. Recovery: `towerkit camera remove` then `camera add` of the turned camera on its recorded boxes
  (the train and validation scenarios of that dataset), which retrains only that camera's network; the geometric
  baseline's counterpart is a re-surveyed descriptor.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

from towerkit.camera.usable import ONLY_WHEN_ALONE_PX
from towerkit.descriptors import Camera, Registry
from towerkit.evaluate.leakage import refuse_seen_test_scenarios
from towerkit.evaluate.accuracy import MethodResult
from towerkit.evaluate.result import ConditionResult
from towerkit.evaluate.robustness import PATTERNS, miscalibrated, miscalibration_offsets
from towerkit.evaluate.samples import EvalSet, load_eval_set
from towerkit.evaluate.suite import GEOMETRIC, Geometry, LeastSquaresConfig, geometric_result, learned_result
from towerkit.sim.observation.dataset import DatasetConfig
from towerkit.train.config import AddCameraConfig, TrainConfig

#: Name of the learned rows under descriptor errors: the two-view model of the short schedule, so that they compare
#: with the nominal row of the same name (same schedule, true descriptors).
SHORT_TWO_VIEW = "learned two-view (short schedule)"
READDED = "learned, bumped camera re-added (camera add)"
RESURVEYED = "geometric multi-view (re-surveyed descriptor)"

#: (dataset directory, run directory, schedule, the descriptors the dataset was simulated from) -> a trained run.
Trainer = Callable[[Path, Path, TrainConfig, tuple[Camera, ...]], Any]


class RobustnessConfig(BaseModel):
    """Which retrained conditions the benchmark runs and with what budget."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    #: Descriptor offsets (deg) for which a model is trained on data simulated from the believed descriptors.
    miscalibration_deg: tuple[Annotated[float, Field(gt=0.0, le=10.0)], ...] = (0.5,)
    miscalibration_patterns: tuple[str, ...] = PATTERNS
    #: The schedule of those models (the benchmark's short schedule: the one-view model's budget).
    training: TrainConfig = TrainConfig()
    #: The camera bumped after deployment (None: skip) and by how much its true axis turns.
    bump_camera: str | None = "wsss-cam2"
    bump_azimuth_deg: float = 0.5
    bump_elevation_deg: float = 0.5
    add_camera: AddCameraConfig = AddCameraConfig()


@dataclass(frozen=True)
class Miscalibrated:
    offset_deg: float
    pattern: str
    believed: tuple[Camera, ...]
    run_dir: Path

    @property
    def label(self) -> str:
        return f"miscalibration {self.offset_deg:g} deg {self.pattern}"


@dataclass(frozen=True)
class Bumped:
    camera_id: str
    turned: Camera
    data_dir: Path
    readded_run: Path
    min_box_width_px: float
    azimuth_deg: float
    elevation_deg: float

    @property
    def label(self) -> str:
        return f"{self.camera_id} bumped az {self.azimuth_deg:+g}, el {self.elevation_deg:+g} deg"


@dataclass(frozen=True)
class RobustnessRuns:
    """What `prepare` trained and simulated; `conditions` scores it."""

    reference_run: Path
    miscalibrated: tuple[Miscalibrated, ...] = ()
    bumped: Bumped | None = None
    runs: dict[str, Path] = field(default_factory=dict)


def _complete(path: Path, marker: str) -> bool:
    return (path / marker).is_file()


def _simulate(registry: Registry, airport: str, runway: str, cameras: list[Camera], config: DatasetConfig, out: Path,
              reuse: bool) -> Path:
    from towerkit.sim.observation.dataset import generate_dataset

    if not (reuse and _complete(out, "manifest.json")):
        generate_dataset(registry.airport(airport), runway, cameras, config, out)
    return out


def prepare(
    out: Path,
    reference_run: Path,
    airport: str,
    runway: str,
    camera_ids: tuple[str, ...],
    dataset: DatasetConfig,
    config: RobustnessConfig,
    registry: Registry,
    trainer: Trainer,
    reuse: bool = False,
    threads: int = 1,
) -> RobustnessRuns:
    """Simulate the believed-descriptor and the bumped-camera datasets under `out`, train a model on each
    believed-descriptor dataset with `trainer`, and re-add the bumped camera with `camera add` (runs that exist
    are reused with `reuse`)."""
    cameras = [registry.camera(c) for c in camera_ids]
    runs: dict[str, Path] = {}
    miscal = []
    for offset in config.miscalibration_deg:
        for pattern in config.miscalibration_patterns:
            offsets = miscalibration_offsets(camera_ids, offset, pattern)
            believed = [miscalibrated(c, *offsets[c.id]) for c in cameras]
            name = f"miscal-{offset:g}-{pattern}"
            data = _simulate(registry, airport, runway, believed, dataset, out / "data" / name, reuse)
            run = out / "runs" / name
            if not (reuse and _complete(run, "config.json")):
                trainer(data, run, config.training.model_copy(update={"threads": threads}), tuple(believed))
            item = Miscalibrated(offset, pattern, tuple(believed), run)
            runs[f"{SHORT_TWO_VIEW} under {item.label}"] = run
            miscal.append(item)
    bumped = None
    if config.bump_camera is not None:
        bumped = _bump(out, reference_run, airport, runway, cameras, dataset, config, registry, reuse, threads)
        runs[READDED] = bumped.readded_run
    return RobustnessRuns(reference_run, tuple(miscal), bumped, runs)


def _bump(out: Path, reference_run: Path, airport: str, runway: str, cameras: list[Camera], dataset: DatasetConfig,
          config: RobustnessConfig, registry: Registry, reuse: bool, threads: int) -> Bumped:
    from towerkit.train import add_camera, read_config, remove_camera

    camera_id = str(config.bump_camera)
    turned = miscalibrated(registry.camera(camera_id), config.bump_azimuth_deg, config.bump_elevation_deg)
    actual = [turned if c.id == camera_id else c for c in cameras]
    data = _simulate(registry, airport, runway, actual, dataset, out / "data" / f"bumped-{camera_id}", reuse)
    without = out / "runs" / f"learned-without-{camera_id}"
    readded = out / "runs" / f"learned-{camera_id}-readded"
    if not (reuse and _complete(readded, "config.json")):
        remove_camera(reference_run, camera_id, without)
        add_camera(without, turned, data, readded, config.add_camera.model_copy(update={"threads": threads}))
    record = next(c for c in read_config(readded).cameras if c.id == camera_id)
    return Bumped(camera_id, turned, data, readded, float(record.min_box_width_px), config.bump_azimuth_deg,
                  config.bump_elevation_deg)


def _positioner(run_dir: Path) -> Any:
    """The run's TorchPositioner as trained (its own descriptors: the believed ones, or the re-added camera's)."""
    from towerkit.train import TorchPositioner

    return TorchPositioner.load(run_dir)


Kept = dict[tuple[str, str], tuple[MethodResult, EvalSet]]


def conditions(
    runs: RobustnessRuns, geometry: Geometry, samples: EvalSet, data_dir: Path,
    least_squares: LeastSquaresConfig = LeastSquaresConfig(),
) -> tuple[list[ConditionResult], Kept]:
    """Score the prepared conditions on the benchmark's test samples (a `towerkit.workflows.evaluate_runs`
    ConditionHook once bound to `runs` and `data_dir`)."""
    from towerkit.data import load_dataset
    from towerkit.train import read_config

    out: list[ConditionResult] = []
    kept: Kept = {}
    table = load_dataset(data_dir).scenarios

    def keep(label: str, results: list[MethodResult], subset: EvalSet) -> tuple[Any, ...]:
        kept.update({(label, r.method): (r, subset) for r in results})
        return tuple(r.metrics for r in results)

    for item in runs.miscalibrated:
        refuse_seen_test_scenarios(item.run_dir, read_config(item.run_dir).dataset, table, data_dir)
        learned = learned_result(SHORT_TWO_VIEW, _positioner(item.run_dir), geometry, samples,
                                 "trained on boxes simulated from the believed descriptors")
        believed = [next(c for c in item.believed if c.id == cid) for cid in samples.camera_ids]
        geometric = geometric_result(GEOMETRIC, geometry, samples, least_squares, cameras=believed,
                                     description="least squares with the believed descriptors")
        offsets = ", ".join(f"{c.id}: az {c.orientation.azimuth_deg - t.orientation.azimuth_deg:+.2g}, "
                            f"el {c.orientation.elevation_deg - t.orientation.elevation_deg:+.2g} deg"
                            for c, t in zip(believed, geometry.cameras))
        out.append(ConditionResult(
            condition=item.label, kind="miscalibration", methods=keep(item.label, [learned, geometric], samples),
            note=f"believed descriptors off ({offsets}): the learned model was trained on data simulated from them "
                 f"({item.run_dir}), the geometric baseline solves with them; test observations from the true pose"))
    if runs.bumped is not None:
        out += _bumped_conditions(runs, geometry, least_squares, keep)
    return out, kept


def _bumped_conditions(runs: RobustnessRuns, geometry: Geometry, least_squares: LeastSquaresConfig,
                       keep: Callable[[str, list[MethodResult], EvalSet], tuple[Any, ...]]) -> list[ConditionResult]:
    from towerkit.workflows.evaluate_runs import REFERENCE

    bumped = runs.bumped
    assert bumped is not None
    samples, _ = load_eval_set(bumped.data_dir, split="test")
    samples = samples.with_any_detection()
    if tuple(samples.camera_ids) != tuple(c.id for c in geometry.cameras):
        raise ValueError(f"bumped dataset cameras {samples.camera_ids} differ from the benchmark's")
    label = f"{bumped.label}, no retraining"
    drifted = [
        learned_result(REFERENCE, _positioner(runs.reference_run), geometry, samples,
                       "trained before the bump"),
        geometric_result(GEOMETRIC, geometry, samples, least_squares, description="surveyed (pre-bump) descriptors"),
    ]
    resurveyed = [bumped.turned if c.id == bumped.camera_id else c for c in geometry.cameras]
    label_add = f"{bumped.label}, after camera add"
    width = ("only when alone" if bumped.min_box_width_px >= ONLY_WHEN_ALONE_PX
             else f"boxes >= {bumped.min_box_width_px:g} px")
    recovered = [
        learned_result(READDED, _positioner(bumped.readded_run), geometry, samples,
                       f"{bumped.camera_id}'s network retrained on its post-bump boxes, estimator frozen"),
        geometric_result(RESURVEYED, geometry, samples, least_squares, cameras=resurveyed,
                         description="least squares with the bumped camera's true descriptor"),
    ]
    return [
        ConditionResult(condition=label, kind="pose_drift", methods=keep(label, drifted, samples),
                        note=f"{bumped.camera_id}'s true axis turned after training ({bumped.data_dir}); the model "
                             "and the descriptors are those of before"),
        ConditionResult(condition=label_add, kind="pose_drift", methods=keep(label_add, recovered, samples),
                        note=f"`camera remove` + `camera add` of {bumped.camera_id} on its recorded (post-bump) boxes "
                             f"of the train/validation scenarios ({bumped.readded_run}); usable range chosen on "
                             f"validation: {width}"),
    ]
