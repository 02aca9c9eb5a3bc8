"""Fine-tuning the calibration networks on recorded detections with surveillance truth (`towerkit camera finetune`),
the paper's stated future work: the estimator (the shared LSTM or the anchored fusion) stays frozen, as when a camera
is added, and only the listed cameras' calibration nets and aux heads learn from the tower's own boxes.

Why only those: a camera's quirks (its detector's habits, a lens the descriptor does not describe exactly, a mount
that settled) are what its calibration net is for, and a few minutes of recording are far too little to retrain the
estimator without forgetting what the simulator taught it. Two steps: for a geometry-anchored model, each camera's
geometric front is refitted on the recording (the effective span, range x angular box width, and the centre
offset, as training fits them on simulated boxes: a detector that draws its boxes 8 % narrow gets an 8 % narrower
span), kept only when the validation blocks improve; then the nets learn with Eq. 1 (truth + cross-view
consistency) plus the frozen estimator's loss on the truth (the anchored models' pose correction only with `pose`). The recording is cut into consecutive blocks per approach
(towerkit.train.observations.block_roles): training blocks, validation blocks (the weights kept are the best there,
the starting weights included, so a fine-tune never leaves validation worse) and test blocks (the before / after
figures), so held-out frames cover every distance yet are not neighbours of training frames.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import torch
from pydantic import Field

from towerkit.data import FrameSets
from towerkit.errors import DataError, ModelMismatchError
from towerkit.geo import RunwayFrame
from towerkit.train.checkpoint import load_run, run_cameras, save_run
from towerkit.train.config import PhaseConfig, PositiveInt, RunSettings
from towerkit.train.history import read_history, write_history
from towerkit.train.loop import PhaseOutcome, run_phase, set_threads_and_seed
from towerkit.train.losses import calibration_loss, estimator_loss
from towerkit.train.progress import Reporter, SilentReporter
from towerkit.train.tensors import predict, subset_rows, to_tensors
from towerkit.train.validation import error_summary, head_row


class FinetuneConfig(RunSettings):
    """The fine-tune of existing cameras' calibration nets against the frozen estimator."""

    #: Cameras whose calibration net and aux head learn (empty: every camera the recording has boxes of).
    cameras: tuple[str, ...] = ()
    #: The nets start trained; a recording is minutes, not the simulator's hours: small batches, so a few thousand
    #: frame-sets still give tens of steps an epoch.
    phase: PhaseConfig = PhaseConfig(epochs=20, lr=5e-4, patience=5)
    batch_size: PositiveInt = 128
    samples_per_epoch: PositiveInt | None = 20_000
    #: Also learn the anchored models' pose correction (radians: one Adam step at the nets' rate moves the camera's
    #: pointing by ~0.03 deg, tens of metres at 10 NM); off, a settled mount is for `towerkit camera add` / a survey.
    pose: bool = False
    #: Weight of the frozen estimator's loss beside Eq. 1.
    estimator_weight: Annotated[float, Field(ge=0.0)] = 2.0


@dataclass(frozen=True)
class FinetuneResult:
    """The new run, the cameras tuned, the held-out (test-block) error before and after, and the phase."""

    run_dir: Path
    cameras: tuple[str, ...]
    before: dict[str, Any]
    after: dict[str, Any]
    outcome: PhaseOutcome
    seconds: float


def finetune_calibration(run_dir: Path | str, frames: FrameSets, roles: np.ndarray, out_run_dir: Path | str,
                         source: str, config: FinetuneConfig = FinetuneConfig(),
                         reporter: Reporter | None = None) -> FinetuneResult:
    """Fine-tune the run's calibration nets on `frames` (recorded boxes with truth; `roles` train / val / test per
    row) and write the new run directory; `source` names the recording in the run's lineage."""
    started = time.perf_counter()
    reporter = reporter or SilentReporter()
    set_threads_and_seed(config.threads, config.seed)
    old_model, old_config = load_run(run_dir)
    model = copy.deepcopy(old_model)  # the one that learns; old_model scores the "before"
    unknown = sorted(set(frames.camera_ids) - set(model.camera_ids))
    if unknown:
        raise ModelMismatchError(f"{source}: cameras {unknown} are not the model's ({list(model.camera_ids)}); add them "
                                 "with `towerkit camera add` first")
    frames = frames.select_cameras(model.camera_ids)
    seen = [c for i, c in enumerate(model.camera_ids) if frames.detected[:, i].any()]
    tuned = tuple(config.cameras) or tuple(seen)
    missing = sorted(set(tuned) - set(seen))
    if missing:
        raise DataError(f"{source}: no box of camera(s) {missing} to fine-tune on (boxes of {seen})")
    slots = [model.camera_ids.index(c) for c in tuned]
    data = to_tensors(frames, model)
    located = frames.detected.any(axis=1)
    train_set, val_set, test_set = (subset_rows(data, (roles == role) & located) for role in ("train", "val", "test"))
    if not len(train_set) or not len(val_set):
        raise DataError(f"{source}: too few frame-sets with boxes to fine-tune ({len(train_set)} train, "
                        f"{len(val_set)} validation); record longer")
    for parameter in model.parameters():
        parameter.requires_grad_(False)
    trainable = [p for c in tuned for name, p in (*model.calibration[c].named_parameters(),
                                                  *model.aux[c].named_parameters())
                 if config.pose or not name.endswith("pose_correction")]
    for parameter in trainable:
        parameter.requires_grad_(True)
    kind, beta = config.loss, config.huber_beta
    frame = RunwayFrame.of(old_config.airport_descriptor(), old_config.airport.runway)

    def step(index: torch.Tensor) -> torch.Tensor:
        boxes, detected, target = train_set.boxes[index], train_set.detected[index], train_set.target[index]
        features = model.features(boxes, detected)
        loss = calibration_loss(model.aux_predictions(features), target, detected, kind, beta,
                                config.consistency_weight, cameras=slots)[0]
        estimate = model.estimator(features, detected)
        return loss + config.estimator_weight * estimator_loss(estimate, target, detected, kind, beta)

    def validate() -> tuple[float, list[dict[str, Any]]]:
        estimate, _ = predict(model, val_set.boxes, val_set.detected, config.eval_batch_size)
        loss = float(estimator_loss(estimate, val_set.target, val_set.detected, kind, beta))
        pred_m = model.target_scaler.to_metres(estimate).numpy()
        row = head_row("estimator", pred_m, val_set, val_set.detected.any(dim=1).numpy(), frame, loss)
        return row.get("val_mean_error_m", float("inf")), [row]

    refit = _refit_geometry(model, tuned, train_set, validate) if model.config.anchored else {}
    outcome = run_phase(
        "finetune " + ", ".join(tuned), model, trainable, step, validate, config.phase, len(train_set),
        config.batch_size, config.samples_per_epoch, np.random.default_rng(config.seed), reporter,
        deadline=None if config.max_minutes is None else started + config.max_minutes * 60.0,
        grad_clip=config.grad_clip, validate_first=True,
    )
    for parameter in model.parameters():
        parameter.requires_grad_(True)
    model.eval()
    held = test_set if len(test_set) else val_set
    before = error_summary(old_model, held, config.eval_batch_size)
    after = error_summary(model, held, config.eval_batch_size)
    new_config = old_config.model_copy(update={
        "training": {**old_config.training, "finetune_recorded": config.model_dump(mode="json")},
        "metrics": {**old_config.metrics, "finetune_recorded": {
            "source": source, "cameras": list(tuned), "held_out": "test blocks" if len(test_set) else "val blocks",
            "geometry_refit": refit,
            "before": before, "after": after}},
        "lineage": (*old_config.lineage, f"fine-tuned the calibration of {', '.join(tuned)} on {source}"),
    })
    save_run(out_run_dir, model, new_config, run_cameras(run_dir).values())
    previous = Path(run_dir) / "history.csv"
    rows = read_history(previous).to_dict("records") if previous.is_file() else []
    write_history(Path(out_run_dir) / "history.csv", [*rows, *outcome.history])
    return FinetuneResult(Path(out_run_dir), tuned, before, after, outcome, time.perf_counter() - started)


def _refit_geometry(model: Any, cameras: tuple[str, ...], train_set: Any, validate: Any) -> dict[str, Any]:
    """An anchored model's geometric front per tuned camera refitted on the recording's training blocks: the
    effective span (range x angular width: a detector that draws its boxes narrow has a narrower one) and the
    centre offset (where its box centre sits on the aircraft), as training fits them on simulated boxes. Kept only
    when the validation blocks improve; returns, per camera, the old and new values and whether they were kept."""
    from towerkit.model.geometry import effective_span_m, fit_centre_offset_m

    before, _ = validate()
    old = {}
    for camera_id in cameras:
        slot = model.camera_ids.index(camera_id)
        front = model.calibration[camera_id].geometry
        rows = train_set.frames.detected[:, slot]
        boxes, truth = train_set.frames.boxes_px[rows, slot], train_set.frames.runway_m[rows]
        old[camera_id] = (float(front.span_m), front.centre_offset_m.detach().numpy().copy())
        with torch.no_grad():
            front.span_m.fill_(effective_span_m(front.position_m.numpy(), float(front.intrinsics[0]), boxes, truth))
            front.centre_offset_m.copy_(torch.as_tensor(fit_centre_offset_m(front, boxes, truth)))
    after, _ = validate()
    kept = after < before
    out = {}
    for camera_id, (span, offset) in old.items():
        front = model.calibration[camera_id].geometry
        out[camera_id] = {"span_m": [span, float(front.span_m)], "kept": bool(kept)}
        if not kept:
            with torch.no_grad():
                front.span_m.fill_(span)
                front.centre_offset_m.copy_(torch.as_tensor(offset))
    return {**out, "val_mean_error_m": [before, after]}


def frames_of_recording(aligned: Any) -> FrameSets:
    """An aligned recording (towerkit.recorded.AlignedRecording) as training frame-sets, one scenario per approach."""
    geodetic = np.stack([aligned.lat_deg, aligned.lon_deg, aligned.h_ell_m], axis=1)
    return FrameSets(tuple(aligned.camera_ids), np.asarray(aligned.approach, dtype=str),
                     np.asarray(aligned.frame, np.int64), np.asarray(aligned.boxes_px, np.float32),
                     np.asarray(aligned.detected, bool), np.asarray(aligned.runway_m, np.float64), geodetic,
                     np.asarray(aligned.dtt_nm, np.float64))


__all__ = ["FinetuneConfig", "FinetuneResult", "finetune_calibration", "frames_of_recording"]
