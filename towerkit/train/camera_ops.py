"""Change a trained model's cameras without retraining it (paper IV.B): add one camera by training only its
calibration net + aux head against the frozen estimator and frozen other cameras, or remove one.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from towerkit.data import Dataset, FrameSets, load_dataset
from towerkit.descriptors import Airport, Camera, descriptor_sha256
from towerkit.errors import DataError, ModelMismatchError
from towerkit.geo import RunwayFrame
from towerkit.model import CameraShape, PositionModel, with_cameras
from towerkit.camera.usable import ONLY_WHEN_ALONE_PX
from towerkit.model.geometry import CameraPose
from towerkit.model.recurrence import fast_recurrence
from towerkit.train.checkpoint import RunConfig, camera_record, load_run, run_cameras, save_run
from towerkit.train.config import AddCameraConfig
from towerkit.train.validation import error_summary, head_row, one_view_summary
from towerkit.train.history import read_history, write_history
from towerkit.train.loop import PhaseOutcome, run_phase, set_threads_and_seed
from towerkit.train.losses import calibration_loss, elementwise_loss, estimator_loss, masked_mean
from towerkit.train.observations import block_roles, load_observations
from towerkit.train.progress import Reporter, SilentReporter
from towerkit.train.scoring import summarise
from towerkit.train.split import split_scenarios
from towerkit.train.tensors import (
    TensorSet, epoch_subset, fit_normalisation, predict_estimate, predict_features, subset_rows, to_tensors,
)


@dataclass
class AddCameraResult:
    """Accuracy on held-out frames before and after adding the camera (train.metrics.summarise dicts)."""

    run_dir: Path
    camera_id: str
    config: RunConfig
    without_camera: dict[str, Any]
    with_camera: dict[str, Any]
    with_camera_all_frames: dict[str, Any]
    camera_alone: dict[str, Any]
    phase: PhaseOutcome  # stage 2: aligned to the frozen estimator
    seconds: float
    calibration_phase: PhaseOutcome | None = None  # stage 1: Eq. 1 only
    min_box_width_px: float = 0.0  # the usable range chosen on validation frames (towerkit.camera.usable)


#: Why stage 2 did not run (`AddCameraConfig.estimator_alignment` "auto" and an estimator that reads no learned feature).
SKIPPED_ALIGNMENT = "skipped: the frozen estimator reads only the cameras' geometry"


def _stage_record(outcome: PhaseOutcome) -> dict[str, Any]:
    """What one add-camera stage did, for config.json's metrics (the benchmark's budgets read it)."""
    return {"name": outcome.name, "epochs_run": outcome.epochs_run, "best_epoch": outcome.best_epoch,
            "stopped": outcome.stopped, "seconds": round(outcome.seconds, 2)}


def _check_new_camera(config: RunConfig, camera: Camera) -> None:
    if camera.id in config.camera_ids:
        raise ModelMismatchError(
            f"model already has camera {camera.id!r}; remove it first (`towerkit camera remove`) or use a new id"
        )
    if (camera.airport, camera.runway) != (config.airport.icao, config.airport.runway):
        raise ModelMismatchError(
            f"camera {camera.id} watches {camera.airport} {camera.runway}, the model {config.airport.icao} "
            f"{config.airport.runway}"
        )


def _observation_frames(
    path: Path, config: RunConfig, camera: Camera, frame: RunwayFrame, settings: AddCameraConfig
) -> tuple[FrameSets, np.ndarray]:
    """Frame-sets with the new camera's boxes (and the others' where detected) and a train/val/test role per row."""
    if path.is_dir():
        dataset = load_dataset(path)
        where = (dataset.manifest.get("airport"), dataset.manifest.get("runway"))
        if where != (config.airport.icao, config.airport.runway):
            raise ModelMismatchError(
                f"{path}: dataset is for {where[0]} {where[1]}, the model for {config.airport.icao} {config.airport.runway}"
            )
        if camera.id not in dataset.camera_sha256:
            dataset = with_simulated_camera(dataset, camera, config.airport_descriptor())
        recorded = dataset.camera_sha256
        if recorded[camera.id] and recorded[camera.id] != descriptor_sha256(camera):
            raise ModelMismatchError(f"{path}: dataset camera {camera.id} was simulated from a different descriptor")
        changed = sorted(c.id for c in config.cameras if recorded.get(c.id) and recorded[c.id] != c.sha256)
        if changed:
            raise ModelMismatchError(
                f"{path}: dataset cameras {changed} were simulated from other descriptors than the model's (sha256)"
            )
        split = split_scenarios(dataset.scenarios, settings.val_scenarios, settings.seed)
        frames = dataset.frames
        roles = np.full(len(frames), "", dtype=object)
        for role in ("train", "val", "test"):
            roles[np.isin(frames.scenario_id, list(getattr(split, role)))] = role
        return frames, roles
    frames = load_observations(path, frame)
    if camera.id not in frames.camera_ids:
        raise DataError(f"{path}: no rows for camera {camera.id} (has {list(frames.camera_ids)})")
    unknown = sorted(set(frames.camera_ids) - set(config.camera_ids) - {camera.id})
    if unknown:
        raise DataError(f"{path}: rows for cameras {unknown} that are neither the model's nor the new one")
    return frames, block_roles(frames)


def with_simulated_camera(dataset: Dataset, camera: Camera, airport: Airport) -> Dataset:
    """The dataset plus the boxes the simulator would have written for `camera` (towerkit.sim.observation.dataset.observe_new_camera:
    the same truth, the same noise model, the camera's own noise stream)."""
    from towerkit.sim.observation.dataset import observe_new_camera

    record = {"id": camera.id, "sha256": descriptor_sha256(camera), "width_px": camera.intrinsics.width_px,
              "height_px": camera.intrinsics.height_px}
    return dataset.with_camera(record, observe_new_camera(dataset, camera, airport))


def add_camera(
    run_dir: Path | str,
    camera: Camera,
    observations: Path | str,
    out_run_dir: Path | str,
    config: AddCameraConfig = AddCameraConfig(),
    reporter: Reporter | None = None,
) -> AddCameraResult:
    """Train only `camera`'s CalibrationNet + AuxHead (everything else frozen) and write the new run directory.

    `observations` is a dataset directory (holding boxes for the new camera, or else they are simulated from its
    truth with towerkit.sim's observe_new_camera) or an observations CSV (towerkit.train.observations).
    Two stages, like the original cameras' training: (1) Eq. 1 alone for the new camera, the frozen cameras' aux
    outputs as the consistency target (cheap, no LSTM pass); (2) Eq. 1 plus the frozen estimator's loss with the new
    camera's vector fed with a random subset of the others (all, some, or none), which aligns the new features to
    what the frozen estimator reads (skipped for an estimator that reads none: `AddCameraConfig.estimator_alignment`).
    Then the camera's usable range (towerkit.camera.usable) is chosen on validation frames (`_choose_min_box_width`)
    and stored with its camera record.
    """
    started = time.perf_counter()
    reporter = reporter or SilentReporter()
    set_threads_and_seed(config.threads, config.seed)
    old_model, old_config = load_run(run_dir)
    _check_new_camera(old_config, camera)
    frame = RunwayFrame.of(old_config.airport_descriptor(), old_config.airport.runway)
    # Every stage reports progress (reading or simulating boxes, training, choosing the range, scoring): no
    # stretch of an add-camera run is silent.
    reporter.start_phase("read boxes", 1, 1)
    frames, roles = _observation_frames(Path(observations), old_config, camera, frame, config)
    reporter.advance()
    reporter.end_phase("read boxes")
    reporter.start_phase("prepare", 1, 1)  # new slot, normalisation, tensors, the frozen cameras' aux targets
    pose = None
    if old_model.config.anchored:
        pose = CameraPose.of(camera, old_config.airport_descriptor(), old_config.airport.runway)
    shapes = [*old_model.cameras, CameraShape(camera.id, camera.intrinsics.width_px, camera.intrinsics.height_px, pose=pose)]
    torch.manual_seed(config.seed)
    model = with_cameras(old_model, shapes)
    if config.init_from is not None:
        if config.init_from not in old_model.camera_ids:
            raise ModelMismatchError(f"init_from {config.init_from!r} is not a camera of the model {old_model.camera_ids}")
        model.calibration[camera.id].mlp.load_state_dict(old_model.calibration[config.init_from].mlp.state_dict())
        model.aux[camera.id].load_state_dict(old_model.aux[config.init_from].state_dict())
    slot = model.camera_ids.index(camera.id)
    frames = frames.select_cameras(model.camera_ids)
    new_detected = frames.detected[:, slot]
    train_rows = (roles == "train") & new_detected
    if not train_rows.any():
        raise DataError(f"{observations}: no training frame where camera {camera.id} detected the aircraft")
    fit_normalisation(model, frames.take(np.flatnonzero(train_rows)), cameras=(camera.id,))
    for parameter in model.parameters():
        parameter.requires_grad_(False)
    trainable = [*model.calibration[camera.id].parameters(), *model.aux[camera.id].parameters()]
    for parameter in trainable:
        parameter.requires_grad_(True)
    data = to_tensors(frames, model)
    train_set = subset_rows(data, train_rows)
    val_rows = (roles == "val") & new_detected
    val_set = subset_rows(data, val_rows if val_rows.any() else train_rows)
    val_set = epoch_subset(val_set, config.epoch_val_frames)  # the per-epoch validation (config.epoch_val_frames)
    kind, beta = config.loss, config.huber_beta
    alone = torch.zeros(1, len(model.camera_ids), dtype=torch.bool)
    alone[0, slot] = True
    subset_generator = torch.Generator().manual_seed(config.seed + 1)

    # Stage 2 runs only for an estimator that reads the learned features (or when asked: estimator_alignment).
    align = config.estimator_alignment == "always" or model.estimator.reads_learned_features
    # The frozen cameras' features never change: computed once (the new slot's column is recomputed in each step).
    # Without stage 2 only their learned part is read (stage 1's consistency targets).
    with torch.no_grad():
        frozen_features = predict_features(model, train_set.boxes, train_set.detected, config.eval_batch_size,
                                           learned_only=not align)
        val_frozen = (predict_features(model, val_set.boxes, val_set.detected, config.eval_batch_size) if align
                      else torch.zeros(0))

    def with_new(frozen: torch.Tensor, boxes: torch.Tensor, detected: torch.Tensor) -> torch.Tensor:
        """`model.features(boxes, detected)`, the frozen cameras' columns taken from `frozen`."""
        live = model.camera_features(camera.id, boxes[:, slot], detected[:, slot])
        return torch.cat([frozen[:, :slot], live.unsqueeze(1), frozen[:, slot + 1:]], dim=1)

    def step(index: torch.Tensor) -> torch.Tensor:
        boxes, detected, target = train_set.boxes[index], train_set.detected[index], train_set.target[index]
        features = with_new(frozen_features[index], boxes, detected)
        aux = model.aux_predictions(features)
        loss = calibration_loss(aux, target, detected, kind, beta, config.consistency_weight, cameras=[slot])[0]
        if config.estimator_weight > 0.0:
            # One estimator pass over a random subset per sample: the new camera always, each other camera with
            # probability others_keep (so "with all", "with some" and "alone" all occur, mostly "with all").
            keep = torch.rand(detected.shape, generator=subset_generator) < config.others_keep
            subset = detected & (keep | alone)
            estimate = model.estimator(features, subset)
            loss = loss + config.estimator_weight * estimator_loss(estimate, target, subset, kind, beta)
        return loss

    def validate() -> tuple[float, list[dict[str, Any]]]:
        rows = []
        with torch.no_grad():
            features = with_new(val_frozen, val_set.boxes, val_set.detected)
        for head, detected in (("estimator", val_set.detected), (f"estimator:{camera.id}", val_set.detected & alone)):
            estimate = predict_estimate(model, val_set.boxes, detected, config.eval_batch_size, features)
            loss = float(estimator_loss(estimate, val_set.target, detected, kind, beta))
            pred_m = model.target_scaler.to_metres(estimate).numpy()
            rows.append(head_row(head, pred_m, val_set, detected.any(dim=1).numpy(), frame, loss))
        # Score: the mean of "with all cameras" and "new camera alone", so the kept weights serve both uses.
        scores = [row.get("val_mean_error_m", float("inf")) for row in rows]
        return 0.5 * (scores[0] + scores[1]), rows

    # Stage 1 runs only the new camera's net: the frozen cameras' aux outputs (the consistency targets) are
    # computed once, and validation scores the new aux head alone (no estimator pass).
    def new_aux(boxes: torch.Tensor, detected: torch.Tensor) -> torch.Tensor:
        # the learned part alone, as aux_predictions reads it (an anchored model's geometry is not computed)
        return model.aux[camera.id](model.camera_features(camera.id, boxes[:, slot], detected, learned_only=True))

    frozen_aux = torch.zeros(0)
    if config.calibration.epochs > 0:
        with torch.no_grad():
            frozen_aux = torch.cat([model.aux_predictions(frozen_features[i:i + config.eval_batch_size])
                                    for i in range(0, len(train_set), config.eval_batch_size)])
    reporter.advance()
    reporter.end_phase("prepare")

    def calibration_step(index: torch.Tensor) -> torch.Tensor:
        boxes, detected, target = train_set.boxes[index], train_set.detected[index], train_set.target[index]
        frozen = frozen_aux[index]
        aux = torch.cat([frozen[:, :slot], new_aux(boxes, detected[:, slot]).unsqueeze(1), frozen[:, slot + 1:]], dim=1)
        return calibration_loss(aux, target, detected, kind, beta, config.consistency_weight, cameras=[slot])[0]

    def validate_calibration() -> tuple[float, list[dict[str, Any]]]:
        detected = val_set.detected[:, slot]
        with torch.no_grad():
            own = new_aux(val_set.boxes, detected)
        loss = float(masked_mean(elementwise_loss(own, val_set.target, kind, beta), detected))
        pred_m = model.target_scaler.to_metres(own).numpy()
        return loss, [head_row(f"aux:{camera.id}", pred_m, val_set, detected.numpy(), frame, loss)]

    deadline = None if config.max_minutes is None else started + config.max_minutes * 60.0
    stage_one_deadline = None if deadline is None else started + 0.4 * config.max_minutes * 60.0
    calibration_outcome = run_phase(
        f"calibrate {camera.id}", model, trainable, calibration_step, validate_calibration, config.calibration,
        len(train_set), config.batch_size, config.calibration_samples_per_epoch,
        np.random.default_rng(config.seed + 2), reporter, deadline=stage_one_deadline, grad_clip=config.grad_clip,
    )
    # The frozen estimator's LSTM runs without its padded steps from here on (towerkit.model.recurrence: same
    # numbers); the model written below runs nn.LSTM.
    with fast_recurrence(model.estimator, old_model.estimator):
        if align:
            outcome = run_phase(
                f"add {camera.id}", model, trainable, step, validate, config.phase, len(train_set), config.batch_size,
                config.samples_per_epoch, np.random.default_rng(config.seed), reporter, deadline=deadline,
                grad_clip=config.grad_clip, validate_first=True,
            )
        else:
            outcome = PhaseOutcome(f"add {camera.id}", stopped=SKIPPED_ALIGNMENT)
        for parameter in model.parameters():
            parameter.requires_grad_(True)
        model.eval()
        gate = (_choose_min_box_width(model, camera.id, data, roles, config, reporter)
                if config.usable_range else 0.0)
        model.set_min_box_width(camera.id, gate)
        reporter.start_phase("score", 1, 1)
        reports = _compare(old_model, model, data, roles, slot, config.eval_batch_size)
        # The box EKF trusts a one-camera seed as this table says: rescored over every camera, the new one
        # included, on the validation split (never the test split the report above may use).
        held = (roles == "val") & data.detected.any(dim=1).numpy()
        one_view = one_view_summary(model, subset_rows(data, held), config.eval_batch_size) if held.any() else None
        reporter.advance()
        reporter.end_phase("score")
    reports["min_box_width_px"] = gate
    reports["stages"] = [_stage_record(o) for o in (calibration_outcome, outcome)]
    reports["seconds"] = round(time.perf_counter() - started, 2)  # up to the report (writing the run follows)
    record = camera_record(camera).model_copy(update={"min_box_width_px": gate})
    new_config = old_config.model_copy(update={
        "cameras": tuple(sorted([*old_config.cameras, record], key=lambda c: c.id)),
        "training": {**old_config.training, "add_camera": {
            **old_config.training.get("add_camera", {}), camera.id: config.model_dump(mode="json")}},
        "metrics": {**old_config.metrics, **({} if one_view is None else {"val_one_view": one_view}),
                    "add_camera": {**old_config.metrics.get("add_camera", {}), camera.id: reports}},
        "lineage": (*old_config.lineage, f"added camera {camera.id} from {observations}"),
    })
    reporter.start_phase("write run", 1, 1)
    saved = save_run(out_run_dir, model, new_config, [*run_cameras(run_dir).values(), camera])
    _write_lineage_history(Path(run_dir), Path(out_run_dir), [*calibration_outcome.history, *outcome.history])
    reporter.advance()
    reporter.end_phase("write run")
    return AddCameraResult(
        Path(out_run_dir), camera.id, saved, reports["without_camera"], reports["with_camera"],
        reports["with_camera_all_frames"], reports["camera_alone"], outcome, time.perf_counter() - started,
        calibration_outcome, gate,
    )


def _choose_min_box_width(
    model: PositionModel, camera_id: str, data: TensorSet, roles: np.ndarray, config: AddCameraConfig,
    reporter: Reporter | None = None,
) -> float:
    """The new camera's usable range (towerkit.camera.usable), chosen on validation frames the old cameras saw.

    Admissible: candidate minimum widths that leave no distance bin worse than the model without the camera (beyond
    max(usable_bin_tolerance_m, usable_bin_tolerance_frac x that bin's error): the validation noise of a bin mean).
    Among those within usable_prefer_within_frac of the best mean error, the widest (the camera used least): when
    the evidence for using it more is marginal, keep the configuration the estimator was proven on. The largest
    candidate (used only when alone) changes nothing on these frames, so it is always admissible."""
    slot = model.camera_ids.index(camera_id)
    old_slots = [i for i in range(len(model.camera_ids)) if i != slot]
    rows = (roles == "val") & data.detected[:, old_slots].any(dim=1).numpy()
    if not rows.any():
        return 0.0
    reporter = reporter or SilentReporter()
    reporter.start_phase("usable range", 1, len(config.min_box_width_candidates_px) + 1)
    common = subset_rows(data, rows)
    admissible: dict[float, float] = {}
    # A width keeps the new camera's view of a sample iff its box is at least that wide (towerkit.camera.usable), so
    # each sample has two estimates over all candidates: with the view (width 0) and without it (never used beside
    # another camera). Two estimator passes, each candidate a per-sample choice between them.
    features = predict_features(model, common.boxes, common.detected, config.eval_batch_size)
    estimates = []
    for width in (0.0, ONLY_WHEN_ALONE_PX):
        model.set_min_box_width(camera_id, width)
        estimate = predict_estimate(model, common.boxes, common.detected, config.eval_batch_size, features)
        estimates.append(model.target_scaler.to_metres(estimate).numpy())
    located = common.detected.any(dim=1).numpy()
    new_width = common.boxes[:, slot, 2].numpy()
    truth = common.frames
    # Every one of these frames has another camera's view, so "without the view" is the old model's estimate (the
    # same frozen estimator over the same frozen features): the reference each bin must not fall behind.
    before = summarise(estimates[1][located], truth.runway_m[located], truth.dtt_nm[located])
    limit = {b["bin_nm"]: b["euclidean_m_mean"] + max(config.usable_bin_tolerance_m,
                                                         config.usable_bin_tolerance_frac * b["euclidean_m_mean"])
             for b in before["bins"]}
    reporter.advance()
    for width in sorted(config.min_box_width_candidates_px):
        pred_m = np.where((new_width >= width)[:, None], estimates[0], estimates[1])
        summary = summarise(pred_m[located], truth.runway_m[located], truth.dtt_nm[located])
        if all(b["euclidean_m_mean"] <= limit[b["bin_nm"]] for b in summary["bins"] if b["n"]):
            admissible[float(width)] = summary["mean_error_m"]
        reporter.advance()
    reporter.end_phase("usable range")
    model.set_min_box_width(camera_id, 0.0)
    if not admissible:
        return float(max(config.min_box_width_candidates_px))
    best = min(admissible.values())
    # Conservative among near-equals: the widest (least-used) range whose mean is within usable_prefer_within_frac.
    return max(w for w, error in admissible.items() if error <= best * (1.0 + config.usable_prefer_within_frac))


def _write_lineage_history(parent: Path, out: Path, rows: list[dict[str, Any]]) -> None:
    """The new run's history.csv: the parent's rows, then the add-camera phase's (its own Fig. 7 curves)."""
    previous = read_history(parent / "history.csv").to_dict("records") if (parent / "history.csv").is_file() else []
    write_history(out / "history.csv", [*previous, *rows])


def _compare(
    old_model: PositionModel, model: PositionModel, data: TensorSet, roles: np.ndarray, slot: int, batch_size: int
) -> dict[str, Any]:
    """Held-out ('test', else 'val') accuracy without the camera (old model), with it, and of the camera alone."""
    held = roles == "test" if (roles == "test").any() else roles == "val"
    old_slots = [i for i in range(len(model.camera_ids)) if i != slot]
    old_detected = data.detected[:, old_slots].any(dim=1).numpy()
    common = subset_rows(data, held & old_detected)
    everything = subset_rows(data, held & data.detected.any(dim=1).numpy())
    reports: dict[str, Any] = {"without_camera": {"n": 0}, "with_camera": {"n": 0}}
    if len(common):
        old_frames = common.frames.select_cameras(old_model.camera_ids)
        old_data = to_tensors(old_frames, old_model)
        reports["without_camera"] = error_summary(old_model, old_data, batch_size)
    reports["with_camera_all_frames"] = {"n": 0}
    alone = torch.zeros_like(everything.detected)
    alone[:, slot] = everything.detected[:, slot]
    if len(everything):
        # one pass over every held-out frame-set a camera saw; "with_camera" is its subset the old cameras saw
        features = predict_features(model, everything.boxes, everything.detected, batch_size)
        pred_m = model.target_scaler.to_metres(
            predict_estimate(model, everything.boxes, everything.detected, batch_size, features)).numpy()
        truth = everything.frames
        reports["with_camera_all_frames"] = summarise(pred_m, truth.runway_m, truth.dtt_nm)
        seen = old_detected[held & data.detected.any(dim=1).numpy()]
        if seen.any():
            reports["with_camera"] = summarise(pred_m[seen], truth.runway_m[seen], truth.dtt_nm[seen])
    own = everything.detected[:, slot]  # the camera alone: only the frames it saw need an estimator pass
    reports["camera_alone"] = (error_summary(model, subset_rows(everything, own.numpy()), batch_size, alone[own],
                                             features=features[own]) if own.any() else {"n": 0})
    return reports


def remove_camera(run_dir: Path | str, camera_id: str, out_run_dir: Path | str) -> RunConfig:
    """Drop one camera's calibration net + aux head; the estimator (which handles any camera count) is kept."""
    model, config = load_run(run_dir)
    if camera_id not in config.camera_ids:
        raise ModelMismatchError(f"model has no camera {camera_id!r} (its cameras: {list(config.camera_ids)})")
    if len(config.camera_ids) == 1:
        raise ModelMismatchError(f"cannot remove {camera_id!r}: it is the model's only camera")
    remaining = [c for c in model.cameras if c.camera_id != camera_id]
    smaller = with_cameras(model, remaining)
    new_config = config.model_copy(update={
        "cameras": tuple(c for c in config.cameras if c.id != camera_id),
        "metrics": {"note": f"metrics of the parent run (with {camera_id}) no longer apply; re-evaluate"},
        "lineage": (*config.lineage, f"removed camera {camera_id}"),
    })
    return save_run(out_run_dir, smaller, new_config, run_cameras(run_dir).values())
