"""Full training (paper IV.B-C): calibration nets + aux heads on Eq. 1, then the estimator with camera dropout on
frozen features, then an optional joint fine-tune; validation on held-out train scenarios after every epoch.

Writes RUN_DIR/model.safetensors, RUN_DIR/config.json and RUN_DIR/history.csv (one row per epoch and head, with the
latitude/longitude MAPE curves of the paper's Fig. 7).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import torch

from towerkit.data import Dataset
from towerkit.sim.flight.fleet import fleet_size_spread
from towerkit.descriptors import Airport, Camera, Registry
from towerkit.errors import DataError
from towerkit.geo import RunwayFrame
from towerkit.model import CameraShape, NetworkConfig, PositionModel
from towerkit.model.geometry import CameraPose
from towerkit.model.recurrence import fast_recurrence
from towerkit.train.augment import BoxJitter, add_virtual_camera
from towerkit.train.checkpoint import CameraRecord, RunConfig, airport_record, save_run
from towerkit.train.config import TrainConfig
from towerkit.train.validation import (error_summary, one_view_summary, single_camera_detections, validate_aux,
                                       validate_estimator)
from towerkit.train.history import write_history
from towerkit.train.loop import PhaseOutcome, run_phase, set_threads_and_seed
from towerkit.train.losses import calibration_loss, drop_one_camera, estimator_loss
from towerkit.train.progress import Reporter, SilentReporter
from towerkit.train.resolve import dataset_cameras
from towerkit.train.split import fit_scenario_records, split_scenarios
from towerkit.train.tensors import TensorSet, epoch_subset, fit_normalisation, predict_features, to_tensors

#: Share of --max-minutes each phase may use (unused time passes on to the next phase).
BUDGET_SHARES = {"calibration": 0.2, "estimator": 0.65, "finetune": 0.15}


@dataclass
class TrainResult:
    run_dir: Path
    config: RunConfig
    model: PositionModel
    phases: list[PhaseOutcome]
    metrics: dict[str, Any]
    seconds: float


def _pose(network: NetworkConfig, camera_id: str, descriptors: dict[str, Camera], airport: Airport,
          runway: str) -> CameraPose | None:
    """The camera's pose for a geometry-anchored model (None for the paper's model, which reads no descriptor)."""
    if not network.anchored:
        return None
    camera = descriptors.get(camera_id)
    if camera is None:
        raise DataError(
            f"camera {camera_id}: an anchored model (--anchor {network.anchor}) needs the camera's descriptor; "
            "pass the descriptor tree the dataset was simulated with (--root), or train with --anchor none"
        )
    return CameraPose.of(camera, airport, runway)


def train(
    dataset: Dataset,
    airport: Airport,
    runway: str,
    out_dir: Path | str,
    config: TrainConfig = TrainConfig(),
    network: NetworkConfig = NetworkConfig(),
    reporter: Reporter | None = None,
    descriptors: tuple[Camera, ...] = (),
) -> TrainResult:
    """Train a PositionModel on `dataset` (split by scenario) and write the run directory `out_dir`, carrying the
    airport and `descriptors` (the dataset's camera descriptors, towerkit.train.resolve.dataset_cameras)."""
    started = time.perf_counter()
    reporter = reporter or SilentReporter()
    out_dir = Path(out_dir)
    set_threads_and_seed(config.threads, config.seed)
    rng = np.random.default_rng(config.seed)
    dropout_generator = torch.Generator().manual_seed(config.seed + 1)
    frame = RunwayFrame.of(airport, runway)
    split = split_scenarios(dataset.scenarios, config.val_scenarios, config.seed)
    frames = dataset.frames.with_any_detection()
    parts = {role: frames.of_scenarios(getattr(split, role)) for role in ("train", "val", "test")}
    if len(parts["train"]) == 0:
        raise DataError(f"{dataset.root}: no frame-set of the training scenarios {list(split.train)} has a detection")
    known = {c.id: c for c in descriptors}
    if network.anchored and not set(frames.camera_ids) <= set(known):
        # not handed over: the default tree's cameras that are the ones the dataset was simulated with
        known = {**{c.id: c for c in dataset_cameras(dataset, Registry.default())}, **known}
    cameras = [CameraShape(cid, *dataset.camera_sizes[cid], pose=_pose(network, cid, known, airport, runway))
               for cid in frames.camera_ids]
    # A fleet's unknown size widens every view's range-from-width spread by the spread of its types' spans, so the
    # anchor's fusion leans on the triangulation instead, and the relative correction is then measured in the fused
    # point's spread (NetworkConfig.correction_scale); zero for one type: a single-type model is unchanged.
    spread = fleet_size_spread(Counter(dataset.aircraft_of(s) for s in split.train))
    if spread > 0.0 and network.anchor == "relative":
        network = network.model_copy(update={"correction_scale": "fused"})
    model = PositionModel(network, cameras)
    jitter = BoxJitter.from_manifest(dataset.manifest)
    fit_normalisation(model, parts["train"],
                      noise=(jitter.centre_sigma_px, jitter.size_sigma_px, jitter.size_sigma_frac + spread))
    data = {role: to_tensors(part, model) for role, part in parts.items()}
    val = data["val"] if len(data["val"]) else data["train"]
    val = epoch_subset(val, config.epoch_val_frames)  # the per-epoch validation; the final metrics read all
    train_set = data["train"]
    # The calibration nets are frozen in the estimator phase: their features of the training and validation
    # frame-sets are computed once when it starts (`frozen`), not in every step (the finetune phase computes its own).
    frozen: dict[str, torch.Tensor] = {}

    def frozen_features(role: str) -> torch.Tensor:
        if role not in frozen:
            source = train_set if role == "train" else val
            frozen[role] = predict_features(model, source.boxes, source.detected, config.eval_batch_size)
        return frozen[role]
    kind, beta = config.loss, config.huber_beta
    budget_s = None if config.max_minutes is None else config.max_minutes * 60.0
    used_share = 0.0

    def deadline(name: str) -> float | None:
        nonlocal used_share
        used_share += BUDGET_SHARES[name]
        return None if budget_s is None else started + budget_s * used_share

    def batch(index: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return train_set.boxes[index], train_set.detected[index], train_set.target[index]

    def calibration_step(index: torch.Tensor) -> torch.Tensor:
        boxes, detected, target = batch(index)
        aux = model.aux_predictions(model.features(boxes, detected))
        return calibration_loss(aux, target, detected, kind, beta, config.consistency_weight)[0]

    def dropped(detected: torch.Tensor) -> torch.Tensor:
        return drop_one_camera(detected, config.camera_dropout, dropout_generator, config.camera_dropout_mode == "batch")

    def augmented(boxes: torch.Tensor, features: torch.Tensor, used: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if config.virtual_camera <= 0.0:
            return features, used
        return add_virtual_camera(model, boxes, features, used, config.virtual_camera, jitter, dropout_generator)

    def estimator_step(index: torch.Tensor) -> torch.Tensor:
        boxes, detected, target = batch(index)
        used = dropped(detected)
        with torch.no_grad():
            features, used = augmented(boxes, frozen_features("train")[index], used)
        return estimator_loss(model.estimator(features, used), target, used, kind, beta)

    def finetune_step(index: torch.Tensor) -> torch.Tensor:
        boxes, detected, target = batch(index)
        features = model.features(boxes, detected)
        sequence, used = augmented(boxes, features, dropped(detected))
        loss = estimator_loss(model.estimator(sequence, used), target, used, kind, beta)
        if config.finetune_aux_weight > 0.0:
            aux = model.aux_predictions(features)
            aux_loss = calibration_loss(aux, target, detected, kind, beta, config.consistency_weight)[0]
            loss = loss + config.finetune_aux_weight * aux_loss
        return loss

    def check_estimator() -> tuple[float, list[dict[str, Any]]]:
        return validate_estimator(model, val, frame, kind, beta, config.eval_batch_size,
                                  features=frozen_features("val"))

    def check_finetune() -> tuple[float, list[dict[str, Any]]]:
        return validate_estimator(model, val, frame, kind, beta, config.eval_batch_size)

    def check_aux() -> tuple[float, list[dict[str, Any]]]:
        return validate_aux(model, val, frame, kind, beta, config.eval_batch_size)

    # A camera's pose correction (anchored model) stays at zero here: the descriptors are this training's
    # calibration; `camera add` fits it for a camera that moved.
    calibration_params = [
        p for name in ("calibration", "aux") for key, p in getattr(model, name).named_parameters()
        if not key.endswith("pose_correction")
    ]
    history: list[dict[str, Any]] = []

    def record(rows: list[dict[str, Any]]) -> None:
        history.extend(rows)
        write_history(out_dir / "history.csv", history)

    common = dict(
        n_train=len(train_set), batch_size=config.batch_size, samples_per_epoch=config.samples_per_epoch, rng=rng,
        reporter=reporter, grad_clip=config.grad_clip, weight_decay=config.weight_decay, on_epoch=record,
    )
    # The estimator's LSTM runs without its padded steps while training (towerkit.model.recurrence: same
    # weights, same numbers); what leaves train() runs nn.LSTM itself.
    with fast_recurrence(model.estimator):
        phases = [
            run_phase("calibration", model, calibration_params, calibration_step, check_aux, config.calibration,
                      deadline=deadline("calibration"), **common),  # type: ignore[arg-type]
            run_phase("estimator", model, list(model.estimator.parameters()), estimator_step, check_estimator,
                      config.estimator, deadline=deadline("estimator"), **common),  # type: ignore[arg-type]
            run_phase("finetune", model, [*calibration_params, *model.estimator.parameters()], finetune_step,
                      check_finetune, config.finetune, deadline=deadline("finetune"), validate_first=True,
                      **common),  # type: ignore[arg-type]
        ]
        metrics = _final_metrics(model, data, config.eval_batch_size, phases)
    write_history(out_dir / "history.csv", history)
    run_config = RunConfig(
        cameras=tuple(
            CameraRecord(id=c.camera_id, sha256=dataset.camera_sha256.get(c.camera_id, ""), width_px=c.width_px,
                         height_px=c.height_px) for c in model.cameras
        ),
        airport=airport_record(airport, runway),
        with_height=network.with_height,
        network=network,
        normalisation=model.standardisation(),
        training=config.model_dump(mode="json"),
        dataset={**dataset.summary(), "split": {"train": list(split.train), "val": list(split.val), "test": list(split.test)},
                 "fit_scenarios": fit_scenario_records(dataset.scenarios, split)},
        metrics=metrics,
        lineage=(f"trained on {dataset.root} ({len(split.train)} train / {len(split.val)} val scenarios)",),
    )
    saved = save_run(out_dir, model, run_config, descriptors)
    model.eval()
    return TrainResult(out_dir, saved, model, phases, metrics, time.perf_counter() - started)


def _final_metrics(model: PositionModel, data: dict[str, TensorSet], batch_size: int, phases: list[PhaseOutcome]) -> dict:
    test = data["test"]
    metrics: dict[str, Any] = {
        "phases": [
            {"name": p.name, "epochs_run": p.epochs_run, "best_epoch": p.best_epoch, "best_score": p.best_score,
             "initial_score": p.initial_score, "stopped": p.stopped, "seconds": round(p.seconds, 2)}
            for p in phases
        ],
    }
    if len(data["val"]):
        metrics["val"] = error_summary(model, data["val"], batch_size)
        one_view = one_view_summary(model, data["val"], batch_size)
        if one_view is not None:
            metrics["val_one_view"] = one_view
    if len(test):
        metrics["test"] = error_summary(model, test, batch_size)
        metrics["test_single_camera"] = {
            camera_id: error_summary(model, test, batch_size, detected)
            for camera_id, detected in single_camera_detections(test).items()
        }
    return metrics
