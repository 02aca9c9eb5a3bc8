"""Fit a per-camera box-scale correction (width and height factors) through a frozen positioner, from a short
recording with truth (issue 12 item 5): no retraining, the estimator's weights are not touched.

The objective is the mean horizontal error (m) in the runway frame over the recording's frame-sets (truth from
surveillance or the simulator). The factors are found by coordinate descent: each camera's width, then height factor
by a bounded 1-D search (scipy's Brent, `minimize_scalar`), for a few rounds; a factor moves only when that cuts the
objective by more than `min_gain` (a flat direction, e.g. the height of a camera that barely matters, stays at 1).
Each evaluation is one batched pass of the positioner over the (subsampled) frame-sets.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.errors import DataError
from towerkit.evaluate.samples import EvalSet
from towerkit.evaluate.suite import predict_eval_set
from towerkit.positioning import Positioner
from towerkit.positioning.box_scale import SCALE_MAX, SCALE_MIN


class BoxScaleFitConfig(BaseModel):
    """Search range, rounds and subsampling of the fit."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    low: Annotated[float, Field(ge=SCALE_MIN, lt=1.0)] = 0.8
    high: Annotated[float, Field(gt=1.0, le=SCALE_MAX)] = 1.25
    rounds: Annotated[int, Field(ge=1, le=10)] = 3
    #: Fit the height factors too (the width carries the range; the height mostly the attitude).
    height: bool = True
    #: Use every k-th frame-set (consecutive frames at 30 fps carry nearly the same information).
    every: Annotated[int, Field(ge=1)] = 3
    #: Relative objective gain a factor change must bring to be kept.
    min_gain: Annotated[float, Field(ge=0.0, lt=0.5)] = 1e-3
    xatol: Annotated[float, Field(gt=0.0, le=0.05)] = 1e-3
    #: Fewer frame-sets with a prediction than this is refused (too short a recording to fit four numbers on).
    min_frames: Annotated[int, Field(ge=1)] = 200


@dataclass(frozen=True)
class BoxScaleFit:
    """The fitted factors (camera id -> (width, height)) and the objective before / after (m)."""

    factors: dict[str, tuple[float, float]]
    before_m: float
    after_m: float
    n_frames: int
    evaluations: int


def _objective(positioner: Positioner, samples: EvalSet, truth: np.ndarray) -> float:
    pred = predict_eval_set(positioner, samples).runway_m
    error = np.hypot(pred[:, 0] - truth[:, 0], pred[:, 1] - truth[:, 1])
    return float(np.nanmean(error)) if np.isfinite(error).any() else float("inf")


def fit_box_scale(positioner: Positioner, samples: EvalSet, config: BoxScaleFitConfig = BoxScaleFitConfig(),
                  where: str = "the recording") -> BoxScaleFit:
    """Factors per camera of `positioner` that minimise its mean horizontal error on `samples` (frames with
    truth: `runway_m`); its own correction, if any, is replaced, not compounded."""
    from scipy.optimize import minimize_scalar

    samples = samples.with_any_detection().take(np.arange(0, len(samples.with_any_detection()), config.every))
    truth = np.asarray(samples.runway_m, np.float64)
    factors = np.ones((len(positioner.camera_ids), 2))
    count = 0

    def cost(values: np.ndarray) -> float:
        nonlocal count
        count += 1
        return _objective(positioner.with_box_scale(values.tolist()), samples, truth)

    before = cost(factors)
    n = int(np.isfinite(predict_eval_set(positioner.with_box_scale(None), samples).runway_m[:, 0]).sum())
    if n < config.min_frames:
        raise DataError(f"{where}: {n} frame-sets with a position after subsampling every {config.every}; the "
                        f"box-scale fit needs at least {config.min_frames} (record longer)")
    current = before
    axes = (0, 1) if config.height else (0,)
    for _ in range(config.rounds):
        moved = False
        for slot in range(len(positioner.camera_ids)):
            for axis in axes:
                def along(value: float, slot: int = slot, axis: int = axis) -> float:
                    trial = factors.copy()
                    trial[slot, axis] = value
                    return cost(trial)

                found = minimize_scalar(along, bounds=(config.low, config.high), method="bounded",
                                        options={"xatol": config.xatol})
                if float(found.fun) < current * (1.0 - config.min_gain):
                    factors[slot, axis], current, moved = float(found.x), float(found.fun), True
        if not moved:
            break
    return BoxScaleFit({c: (round(float(w), 4), round(float(h), 4)) for c, (w, h) in zip(positioner.camera_ids, factors)},
                       before, current, n, count)
