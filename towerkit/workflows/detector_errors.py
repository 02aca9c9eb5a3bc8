"""`towerkit detect-errors fit`: a detector error model (towerkit.detect.fitted_errors) fitted on rendered frames of a
dataset's training scenarios, the detector run exactly as `towerkit run` runs it.

Frames: for each training scenario (not the validation scenarios a run on this dataset holds out: they judge what the
model trained on these errors gives, not the model itself) and camera, short windows of consecutive frames starting
at several distances (the detection stage's running mean and ROI follow consecutive frames, so a window, not single
frames), rendered and detected by the video stage's stream machinery (towerkit.workflows.video_streams: process
pool, content-hash cache). The chosen box of every frame is paired with the renderer's true box.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.descriptors import Registry
from towerkit.detect.backends.oracle import oracle_spec
from towerkit.detect.fitted_errors import FittedErrors, fit_errors
from towerkit.detect.noise import NoiseConfig
from towerkit.detect.spec import DetectorSpec
from towerkit.errors import DataError
from towerkit.sim.rendering.render import RenderConfig
from towerkit.workflows.video_streams import StreamJob, StreamProgress, oracle_seed, run_streams


class FitErrorsConfig(BaseModel):
    """Which frames the model is fitted on and with which detector."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    detector: DetectorSpec = DetectorSpec()
    render: RenderConfig = RenderConfig()
    #: Window starts (NM to touchdown) and length (s): every bin of the approach, a few seconds each.
    window_starts_nm: tuple[float, ...] = (2.5, 3.5, 4.5, 5.5, 6.5, 7.5, 8.5, 9.5)
    window_seconds: Annotated[float, Field(gt=0.0, le=60.0)] = 2.0
    #: Validation scenarios held out as a run on this dataset holds them out (`towerkit train` defaults).
    val_scenarios: Annotated[int, Field(ge=0)] = 3
    seed: int = 0
    min_samples: Annotated[int, Field(ge=1)] = 30


def training_scenarios(dataset: Any, val_scenarios: int, seed: int) -> tuple[list[str], list[str]]:
    """(fit scenarios, validation scenarios): the split `towerkit train` makes with the same settings."""
    from towerkit.train.split import split_scenarios

    split = split_scenarios(dataset.scenarios, val_scenarios, seed)
    return sorted(split.train), sorted(split.val)


def error_jobs(dataset: Any, geometry: Any, scenarios: list[str], config: FitErrorsConfig) -> list[StreamJob]:
    """One stream per (scenario, camera, window)."""
    from towerkit.sim.observation.dataset import stored_trajectory

    noise = NoiseConfig.model_validate(dataset.manifest["noise_model"]["config"])
    table = dataset.scenarios.set_index("scenario_id")
    jobs = []
    for scenario in scenarios:
        trajectory = stored_trajectory(dataset, scenario)
        frames = dataset.truth.loc[dataset.truth["scenario_id"] == scenario, "frame"].to_numpy(np.int64)
        length = max(1, int(round(config.window_seconds * dataset.fps)))
        row = table.loc[scenario]
        for start_nm in config.window_starts_nm:
            if not (trajectory.dtt_nm <= start_nm).any() or trajectory.dtt_nm[0] < start_nm:
                continue
            start = int(np.argmax(trajectory.dtt_nm <= start_nm))
            stop = min(len(trajectory), start + length)
            for camera in geometry.cameras:
                jobs.append(StreamJob(scenario, camera, geometry.airport, dataset.aircraft_of(scenario),
                                      str(row["time_of_day"]), int(row["seed"]), frames[start:stop],
                                      trajectory.slice(start, stop), config.render, config.detector,
                                      oracle_spec(oracle_seed(int(row["seed"]), camera.id), noise)))
    return jobs


def fit_detector_errors(data_dir: Path, out_path: Path, cache_dir: Path, config: FitErrorsConfig = FitErrorsConfig(),
                        registry: Registry | None = None, workers: int = 2, reuse: bool = True,
                        progress: StreamProgress | None = None) -> tuple[FittedErrors, dict[str, Any]]:
    """Render, detect, fit and write `out_path` (JSON, atomically); returns the model and what it took."""
    from towerkit.data import load_dataset
    from towerkit.files import write_text_atomic
    from towerkit.workflows.evaluate_runs import geometry_of

    started = time.perf_counter()
    dataset = load_dataset(data_dir)
    geometry = geometry_of(dataset, registry or Registry.default())
    if sorted({float(c.fps) for c in geometry.cameras}) != [dataset.fps]:
        raise DataError(f"{Path(data_dir) / 'manifest.json'}: the dataset is sampled at {dataset.fps:g} fps, not its "
                        "cameras' rate; the detector needs consecutive camera frames (simulate without --fps changes)")
    fit_ids, val_ids = training_scenarios(dataset, config.val_scenarios, config.seed)
    jobs = error_jobs(dataset, geometry, fit_ids, config)
    if not jobs:
        raise DataError(f"{data_dir}: no training scenario reaches the windows {list(config.window_starts_nm)} NM")
    results, wall_s = run_streams(jobs, Path(cache_dir), workers, reuse, progress)
    tod = np.concatenate([np.full(len(r.frames), j.time_of_day, dtype=object) for j, r in zip(jobs, results)])
    model = fit_errors(np.concatenate([r.truth_xywh for r in results]),
                       np.concatenate([r.detector_xywh for r in results]),
                       np.concatenate([r.visible for r in results]), tod, config.detector.model_dump(mode="json"),
                       source=f"{data_dir}: {len(fit_ids)} training scenarios x {len(geometry.cameras)} cameras, "
                              f"{len(config.window_starts_nm)} windows of {config.window_seconds:g} s",
                       min_samples=config.min_samples)
    write_text_atomic(Path(out_path), model.model_dump_json(indent=1))
    info = {"frames": int(sum(len(r.frames) for r in results)), "streams": len(jobs), "fit_scenarios": fit_ids,
            "held_out_val_scenarios": val_ids, "streams_wall_s": round(wall_s, 1),
            "seconds": round(time.perf_counter() - started, 1)}
    return model, info


def compare_on_validation(runs: dict[str, Path], data_dir: Path, cache_dir: Path, registry: Registry | None = None,
                          workers: int = 2, progress: Any = None) -> dict[str, Any]:
    """Each run on the video path of its validation scenarios (rendered once: every run must hold out the same
    ones), the detector of `towerkit run`: name -> the per-frame and tracked rows (towerkit.evaluate.video). How
    training on the detector's errors is judged against training on the noise model, never on test frames."""
    from towerkit.train import read_config
    from towerkit.workflows.video import DETECTOR_ROW, DETECTOR_TRACKED, VideoConfig, run_video_stage

    held = {name: tuple(read_config(run).dataset.get("split", {}).get("val", ())) for name, run in runs.items()}
    if len(set(held.values())) != 1 or not next(iter(held.values())):
        raise DataError(f"the runs must hold out the same validation scenarios to be compared (they hold {held})")
    config = VideoConfig(split="val", scenarios=next(iter(held.values())), box_ekf=None, reuse=True)
    out: dict[str, Any] = {"validation_scenarios": list(config.scenarios)}
    for name, run in runs.items():
        report = run_video_stage(Path(run), Path(data_dir), Path(cache_dir), None, config, registry, progress, workers)
        detector = config.detector.backend
        rows = {r.name: r for r in report.rows}
        out[name] = {
            "labels": list(report.labels),
            "per_frame_m": [b.euclidean_m.mean for b in rows[DETECTOR_ROW.format(detector=detector)].bins],
            "tracked_m": [b.euclidean_m.mean for b in rows[DETECTOR_TRACKED.format(detector=detector)].bins],
            "oracle_per_frame_m": [b.euclidean_m.mean for b in rows["oracle, per frame"].bins],
            "along_signed_m": [b.along_m.mean for b in rows[DETECTOR_ROW.format(detector=detector)].bins],
        }
    return out


__all__ = ["FitErrorsConfig", "compare_on_validation", "error_jobs", "fit_detector_errors", "training_scenarios"]
