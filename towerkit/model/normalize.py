"""Box and target normalisation shared by the networks, training and inference.

Box features (per camera, before the per-camera standardisation the CalibrationNet holds as buffers):

    u0 = (x_px - (W - 1) / 2) / (W / 2)      centre -> about [-1, 1]; pixel (0, 0) is the top-left pixel's centre
    u1 = (y_px - (H - 1) / 2) / (H / 2)
    u2 = log(max(w_px, 0.5) / W)             log size: a box's width scales like 1 / range, so log(w) is
    u3 = log(max(h_px, 0.5) / H)             linear in log(range) and equally sensitive at 2 NM and at 10 NM

The aircraft on final approach only covers a small part of each image, so after this fixed map every feature is
standardised with the mean and standard deviation of that camera's training boxes (the net then sees unit-scale
inputs; the constants are stored in the checkpoint and travel inside the exported graph).

Targets are the runway-frame components (along_m, cross_m[, up_m]) minus their training mean, divided by one common
scale (the largest component std, along-track), so that the loss is isotropic in metres like the Euclidean error.
"""

from __future__ import annotations

import numpy as np

#: Smallest box side used in the log; detections below 3 px do not exist, this only guards against garbage.
MIN_SIDE_PX = 0.5
#: Floor of a standard deviation, so a constant feature or target never divides by zero.
MIN_STD = 1e-6


def box_features_np(boxes_px: np.ndarray, width_px: float, height_px: float) -> np.ndarray:
    """(..., 4) boxes (x, y, w, h) in px -> (..., 4) float64 fixed features (module docstring). Never mutates input."""
    boxes = np.asarray(boxes_px, dtype=np.float64)
    out = np.empty(boxes.shape, dtype=np.float64)
    out[..., 0] = (boxes[..., 0] - (width_px - 1.0) / 2.0) / (width_px / 2.0)
    out[..., 1] = (boxes[..., 1] - (height_px - 1.0) / 2.0) / (height_px / 2.0)
    out[..., 2] = np.log(np.maximum(boxes[..., 2], MIN_SIDE_PX) / width_px)
    out[..., 3] = np.log(np.maximum(boxes[..., 3], MIN_SIDE_PX) / height_px)
    return out


def fit_standardisation(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std over the first axis of finite rows of (n, k) values; raises ValueError when there are none."""
    values = np.asarray(values, dtype=np.float64)
    finite = values[np.all(np.isfinite(values), axis=1)]
    if len(finite) == 0:
        raise ValueError("no finite rows to fit a normalisation on")
    mean = finite.mean(axis=0)
    std = np.maximum(finite.std(axis=0), MIN_STD)
    return mean, std
