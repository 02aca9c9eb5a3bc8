"""Preloaded training tensors and batched no-grad prediction (no DataLoader: the whole set fits in memory)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from towerkit.data import FrameSets
from towerkit.errors import DataError
from towerkit.model import PositionModel, fit_standardisation
from towerkit.model.geometry import fit_centre_offset_m, fit_effective_span_m
from towerkit.model.normalize import box_features_np


@dataclass(frozen=True)
class TensorSet:
    """boxes (S, N, 4) float32 px (0 where missing), detected (S, N) bool, target (S, O) float32 normalised."""

    frames: FrameSets
    boxes: torch.Tensor
    detected: torch.Tensor
    target: torch.Tensor

    def __len__(self) -> int:
        return int(self.detected.shape[0])


def subset_rows(data: TensorSet, rows: np.ndarray) -> TensorSet:
    """The samples of `data` where `rows` (S,) bool is true, frames and tensors alike."""
    index = np.flatnonzero(rows)
    picked = torch.from_numpy(index)
    return TensorSet(data.frames.take(index), data.boxes[picked], data.detected[picked], data.target[picked])


def epoch_subset(data: TensorSet, frames: int | None) -> TensorSet:
    """Every k-th sample of `data`, k = len // frames (all when k < 2 or `frames` is None): the per-epoch
    validation set (`RunSettings.epoch_val_frames`)."""
    stride = 1 if frames is None else len(data) // frames
    if stride < 2:
        return data
    return subset_rows(data, np.arange(len(data)) % stride == 0)


def to_tensors(frames: FrameSets, model: PositionModel) -> TensorSet:
    """Frame-sets (already in the model's camera slots) -> tensors, targets normalised by the model's scaler."""
    if frames.camera_ids != model.camera_ids:
        raise ValueError(f"frame-sets have cameras {frames.camera_ids}, the model {model.camera_ids}")
    boxes = torch.from_numpy(np.nan_to_num(frames.boxes_px, nan=0.0).astype(np.float32))
    detected = torch.from_numpy(frames.detected.copy())
    n_outputs = model.config.n_outputs
    target = model.target_scaler.normalise(torch.from_numpy(frames.runway_m[:, :n_outputs].copy()))
    return TensorSet(frames, boxes, detected, target)


def fit_normalisation(
    model: PositionModel, frames: FrameSets, cameras: tuple[str, ...] | None = None,
    noise: tuple[float, float, float] = (0.5, 0.5, 0.03),
) -> None:
    """Fit each (or the listed) camera's box standardisation and, for a full training, the target scaler; for a
    geometry-anchored model also each camera's effective span, with `noise` (centre px, size px, size fraction:
    the dataset's detector noise model) for the geometric spreads."""
    for i, camera_id in enumerate(frames.camera_ids):
        if cameras is not None and camera_id not in cameras:
            continue
        net = model.calibration[camera_id]
        width, height = (float(v) for v in net.image_size_px.tolist())
        rows = frames.boxes_px[frames.detected[:, i], i]
        if len(rows) == 0:
            raise DataError(f"camera {camera_id} has no detected box in the training data (cannot fit its normalisation)")
        mean, std = fit_standardisation(box_features_np(rows, width, height))
        net.set_standardisation(torch.from_numpy(mean).float(), torch.from_numpy(std).float())
    if cameras is None:
        n_outputs = model.config.n_outputs
        mean, std = fit_standardisation(frames.runway_m[:, :n_outputs])
        # One scale for every component (the largest std, along-track): the loss then weighs a metre of cross-track
        # or height error like a metre of along-track error, as the Euclidean error does. Per-component scaling
        # would blow the few-metre cross-track errors up by std_along / std_cross (~100x) and let them dominate.
        model.target_scaler.set(mean.tolist(), [float(std.max())] * n_outputs)
    if model.config.anchored:
        _fit_geometry(model, frames, cameras, noise)


def _fit_geometry(
    model: PositionModel, frames: FrameSets, cameras: tuple[str, ...] | None, noise: tuple[float, float, float]
) -> None:
    """Each fitted camera's effective span, and the anchor normalisation = the target scaler's (height: the
    training mean when fitted here, else the one the model's other cameras carry)."""
    scaler = model.target_scaler
    mean = np.zeros(3)
    n_outputs = model.config.n_outputs
    mean[:n_outputs] = scaler.mean_m.numpy()
    if cameras is None:
        mean[2] = float(np.nanmean(frames.runway_m[:, 2]))
    else:
        others = [c for c in model.camera_ids if c not in cameras]
        if others:  # a camera added later shares the others' normalisation and noise model
            reference = model.calibration[others[0]].geometry
            mean[2] = float(reference.anchor_mean_m[2])
            noise = tuple(float(v) for v in reference.noise)  # type: ignore[assignment]
    scale = float(scaler.std_m[0])
    for i, camera_id in enumerate(frames.camera_ids):
        if cameras is not None and camera_id not in cameras:
            continue
        front = model.calibration[camera_id].geometry
        pose = model.cameras[model.camera_ids.index(camera_id)].pose
        if pose is None:
            raise DataError(f"camera {camera_id}: a geometry-anchored model needs the camera's descriptor (pose)")
        rows = frames.detected[:, i]
        span = fit_effective_span_m(pose, frames.boxes_px[rows, i], frames.runway_m[rows])
        offset = fit_centre_offset_m(front, frames.boxes_px[rows, i], frames.runway_m[rows])
        front.set_fit(span, noise, mean, scale, offset)


@torch.no_grad()
def predict(
    model: PositionModel, boxes: torch.Tensor, detected: torch.Tensor, batch_size: int = 8192
) -> tuple[torch.Tensor, torch.Tensor]:
    """Normalised estimator (S, O) and aux (S, N, O) predictions in batches, eval mode, without gradients."""
    was_training = model.training
    model.eval()
    estimates, auxes = [], []
    for start in range(0, boxes.shape[0], batch_size):
        out = model(boxes[start : start + batch_size], detected[start : start + batch_size])
        estimates.append(out.estimate)
        auxes.append(out.aux)
    model.train(was_training)
    n_outputs, n_slots = model.config.n_outputs, len(model.camera_ids)
    if not estimates:
        return torch.zeros(0, n_outputs), torch.zeros(0, n_slots, n_outputs)
    return torch.cat(estimates), torch.cat(auxes)


@torch.no_grad()
def predict_features(model: PositionModel, boxes: torch.Tensor, detected: torch.Tensor,
                     batch_size: int = 8192, learned_only: bool = False) -> torch.Tensor:
    """(S, N, F) feature vectors of every camera slot (`PositionModel.features`, `learned_only` as there) in
    batches, without gradients."""
    was_training = model.training
    model.eval()
    parts = [model.features(boxes[start : start + batch_size], detected[start : start + batch_size], learned_only)
             for start in range(0, boxes.shape[0], batch_size)]
    model.train(was_training)
    if not parts:
        return torch.zeros(0, len(model.camera_ids), 0)
    return torch.cat(parts)


@torch.no_grad()
def predict_aux(model: PositionModel, boxes: torch.Tensor, detected: torch.Tensor, batch_size: int = 8192) -> torch.Tensor:
    """(S, N, O) aux-head predictions alone (no estimator pass): what the calibration phase validates."""
    was_training = model.training
    model.eval()
    parts = [model.aux_predictions(model.features(boxes[start : start + batch_size], detected[start : start + batch_size]))
             for start in range(0, boxes.shape[0], batch_size)]
    model.train(was_training)
    if not parts:
        return torch.zeros(0, len(model.camera_ids), model.config.n_outputs)
    return torch.cat(parts)


@torch.no_grad()
def predict_estimate(model: PositionModel, boxes: torch.Tensor, detected: torch.Tensor, batch_size: int = 8192,
                     features: torch.Tensor | None = None) -> torch.Tensor:
    """(S, O) normalised estimator predictions alone (no aux heads), as `predict` gives them; `features` (S, N, F)
    = `predict_features` of the same boxes, when the calibration nets are frozen and they were computed once."""
    was_training = model.training
    model.eval()
    parts = []
    for start in range(0, boxes.shape[0], batch_size):
        part = slice(start, start + batch_size)
        used = model.usable(boxes[part], detected[part])
        vectors = model.features(boxes[part], detected[part]) if features is None else features[part]
        parts.append(model.estimator(vectors, used))
    model.train(was_training)
    if not parts:
        return torch.zeros(0, model.config.n_outputs)
    return torch.cat(parts)
