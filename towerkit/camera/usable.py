"""A camera's usable range: which detected boxes feed the estimator.

Why: the shared estimator stays frozen when a camera is added (paper IV.B), so a new camera whose far-range boxes
disagree with what the estimator learned from the original cameras can make the fused estimate worse out there
(measured for wsss-cam3 at 8-10 NM, docs/TRAINING.md). Add-camera therefore chooses, on validation frames, a minimum
box width below which that camera's view is left out whenever another camera saw the aircraft; alone, it is still
used (any estimate beats none). A minimum width of 0 means the camera is always used.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: A minimum width no box reaches: the camera is used only when no other camera saw the aircraft.
ONLY_WHEN_ALONE_PX = 1.0e6


def usable_views(boxes_px: np.ndarray, detected: np.ndarray, min_width_px: Sequence[float]) -> np.ndarray:
    """(B, N, 4) px boxes, (B, N) detected mask, (N,) minimum widths -> (B, N) mask of the views to use."""
    detected = np.asarray(detected, dtype=bool)
    gate = np.asarray(min_width_px, dtype=np.float64)
    if not (gate > 0.0).any():
        return detected
    small = detected & (np.asarray(boxes_px)[..., 2] < gate[None, :])
    others = (detected & ~small).any(axis=1, keepdims=True)
    return detected & ~(small & others)
