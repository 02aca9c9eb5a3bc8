"""Per-camera box-scale correction: the width and height factors a camera's detector boxes are multiplied by before
the estimator reads them (issue 12 item 5).

A detector draws its boxes a little differently from the simulator's tight silhouette (wing-tip lights, a YOLO's
habits), and a few per cent of width is hundreds of metres of range at 10 NM. The factors are fitted on a short
recording with truth through the frozen estimator (towerkit.evaluate.box_scale_fit), stored per camera in the run's
config.json and the bundle's manifest, and applied by every `Positioner` (so `towerkit run`, `evaluate` and the
benchmark read the same corrected boxes). (1, 1) is no correction.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

import numpy as np
from pydantic import Field

#: The factors a fit may choose and a config may hold: a box more than 1.5x off is not a box-convention difference.
SCALE_MIN, SCALE_MAX = 0.67, 1.5
ScaleFactor = Annotated[float, Field(ge=SCALE_MIN, le=SCALE_MAX)]
#: (width factor, height factor) of one camera.
BoxScale = tuple[ScaleFactor, ScaleFactor]
NO_SCALE: tuple[float, float] = (1.0, 1.0)


def is_identity(factors: Sequence[Sequence[float]]) -> bool:
    """True when no camera's boxes change."""
    return all(float(w) == 1.0 and float(h) == 1.0 for w, h in factors)


def scale_boxes(boxes_px: np.ndarray, factors: Sequence[Sequence[float]]) -> np.ndarray:
    """(B, N, 4) boxes (x, y, w, h) with each slot's w and h multiplied by its (width, height) factor; the centre is
    kept (docs/CONVENTIONS.md section 5). A new array; the input is not changed."""
    boxes = np.array(boxes_px, copy=True)
    scale = np.asarray(factors, dtype=boxes.dtype).reshape(1, -1, 2)
    if scale.shape[1] != boxes.shape[1]:
        raise ValueError(f"{scale.shape[1]} box-scale factor pairs for {boxes.shape[1]} camera slots")
    boxes[..., 2:4] *= scale
    return boxes
