"""Validation figures per head (estimator or one camera's aux head) and the history rows they become."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from towerkit.geo import RunwayFrame
from towerkit.model import PositionModel
from towerkit.train.losses import LossKind, elementwise_loss, masked_mean
from towerkit.train.scoring import mape_pct, position_errors, summarise
from towerkit.train.tensors import TensorSet, predict_aux, predict_estimate, predict_features


def head_row(
    head: str, pred_m: np.ndarray, data: TensorSet, rows: np.ndarray, frame: RunwayFrame, loss: float
) -> dict[str, Any]:
    """History row for one head's predictions (metres) on the selected sample rows."""
    truth = data.frames
    if not rows.any():
        return {"head": head, "val_loss": loss, "n": 0}
    pred = pred_m[rows]
    errors = position_errors(pred, truth.runway_m[rows])["euclidean_m"]
    lat, lon, _ = frame.runway_to_geodetic(pred[:, 0], pred[:, 1], np.zeros(len(pred)))
    return {
        "head": head,
        "val_loss": loss,
        "val_mean_error_m": float(errors.mean()),
        "val_median_error_m": float(np.median(errors)),
        "val_mape_lat_pct": mape_pct(lat, truth.geodetic[rows, 0]),
        "val_mape_lon_pct": mape_pct(lon, truth.geodetic[rows, 1]),
        "n": int(rows.sum()),
    }


def validate_estimator(
    model: PositionModel, data: TensorSet, frame: RunwayFrame, kind: LossKind, beta: float, batch_size: int,
    detected: torch.Tensor | None = None, features: torch.Tensor | None = None,
) -> tuple[float, list[dict[str, Any]]]:
    """Score = mean Euclidean error (m) of the estimator on samples with >= 1 camera; one history row.
    `features`: the frozen calibration nets' features of `data` (tensors.predict_features), computed once."""
    detected = data.detected if detected is None else detected
    estimate = predict_estimate(model, data.boxes, detected, batch_size, features)
    located = detected.any(dim=1)
    loss = float(masked_mean(elementwise_loss(estimate, data.target, kind, beta), located))
    pred_m = model.target_scaler.to_metres(estimate).numpy()
    row = head_row("estimator", pred_m, data, located.numpy(), frame, loss)
    return row.get("val_mean_error_m", float("inf")), [row]


def validate_aux(
    model: PositionModel, data: TensorSet, frame: RunwayFrame, kind: LossKind, beta: float, batch_size: int,
    cameras: list[int] | None = None,
) -> tuple[float, list[dict[str, Any]]]:
    """Score = mean over cameras of the aux heads' truth loss (Eq. 1, first term); one history row per camera."""
    aux = predict_aux(model, data.boxes, data.detected, batch_size)
    slots = list(range(len(model.camera_ids))) if cameras is None else cameras
    rows, losses = [], []
    for i in slots:
        detected = data.detected[:, i]
        loss = float(masked_mean(elementwise_loss(aux[:, i], data.target, kind, beta), detected))
        losses.append(loss)
        pred_m = model.target_scaler.to_metres(aux[:, i]).numpy()
        rows.append(head_row(f"aux:{model.camera_ids[i]}", pred_m, data, detected.numpy(), frame, loss))
    return float(np.mean(losses)), rows


def error_summary(model: PositionModel, data: TensorSet, batch_size: int, detected: torch.Tensor | None = None,
                  features: torch.Tensor | None = None) -> dict:
    """Per-bin error summary (train.metrics.summarise) of the estimator on samples with >= 1 camera in `detected`
    (default: every detection of `data`); `features` as in `validate_estimator`."""
    detected = data.detected if detected is None else detected
    located = detected.any(dim=1).numpy()
    estimate = predict_estimate(model, data.boxes, detected, batch_size, features)
    pred_m = model.target_scaler.to_metres(estimate).numpy()
    return summarise(pred_m[located], data.frames.runway_m[located], data.frames.dtt_nm[located])


def single_camera_detections(data: TensorSet) -> dict[str, torch.Tensor]:
    """Each camera's detections of `data` alone (every other camera masked out), keyed by camera id."""
    by_camera = {}
    for i, camera_id in enumerate(data.frames.camera_ids):
        only = torch.zeros_like(data.detected)
        only[:, i] = data.detected[:, i]
        by_camera[camera_id] = only
    return by_camera


def one_view_summary(model: PositionModel, data: TensorSet, batch_size: int) -> dict | None:
    """`error_summary` of the estimator on every camera's detections alone, pooled over the cameras (each
    detected view of `data` once): the one-view sigma table of the track filters' seeds
    (towerkit.track.MeasurementNoise.one_view_*). None for a one-camera model, whose every estimate is one view.
    The calibration features are computed once: a camera's feature does not depend on which others are used."""
    if data.detected.shape[1] < 2 or not len(data):
        return None
    features = predict_features(model, data.boxes, data.detected, batch_size)
    preds, truth, dtt = [], [], []
    for i, only in enumerate(single_camera_detections(data).values()):
        seen = only[:, i].numpy()
        estimate = predict_estimate(model, data.boxes, only, batch_size, features)
        preds.append(model.target_scaler.to_metres(estimate).numpy()[seen])
        truth.append(data.frames.runway_m[seen])
        dtt.append(data.frames.dtt_nm[seen])
    return summarise(np.concatenate(preds), np.concatenate(truth), np.concatenate(dtt))
