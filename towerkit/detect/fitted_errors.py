"""A detector error model fitted on rendered frames (issue 12 item 2): what one real detector does to a true box, by
time of day and true box width, measured instead of assumed.

Why: the default noise model (towerkit.detect.noise) draws unbiased sizes, but a real detector has habits: the
`contrast` backend draws noon boxes at 8-10 NM a pixel or two narrow (the faint wing tips), dawn boxes around the
landing lights, and misses more at range. A model trained on unbiased boxes reads those habits as range (a 9 px box
1 px narrow reads ~11 % farther). Fitted once from the detector on rendered training scenarios
(`towerkit detect-errors fit`), the model draws the training boxes in their place (`towerkit simulate
--detector-errors FILE`), so the calibration nets learn this detector's boxes, as the paper's did by training on
YOLOv7's detections.

Per cell (time of day x true-width bin, cameras pooled): the recall (a chosen box on the aircraft, within the match
gate of towerkit.detect.scores, per visible true box) and the mean and spread of the centre offset (px) and of the
relative width and height errors (detected / true - 1). A cell with fewer than `min_samples` pairs falls back to the
width bin over every time, then to the default noise model. Draws are independent per frame (the detector's
errors drift slowly over frames: a per-frame model keeps their bias and spread, not their correlation).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.detect.noise import NoiseConfig
from towerkit.detect.scores import gate_px

#: True-width bin edges (px): the 10 NM aircraft is ~9 px wide in the WSSS cameras, the 2 NM one ~50.
WIDTH_EDGES_PX: tuple[float, ...] = (0.0, 6.0, 9.0, 12.0, 16.0, 22.0, 30.0, 45.0, 1e6)  # finite: JSON
MIN_GATE_PX = 3.0


class ErrorCell(BaseModel):
    """One time of day x width bin: n pairs, recall, centre offset mean / std (px), relative size error mean / std."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    n_visible: Annotated[int, Field(ge=0)]
    n_pairs: Annotated[int, Field(ge=0)]
    recall: Annotated[float, Field(ge=0.0, le=1.0)]
    centre_mean_px: tuple[float, float]
    centre_std_px: tuple[float, float]
    size_rel_mean: tuple[float, float]
    size_rel_std: tuple[float, float]


class FittedErrors(BaseModel):
    """The fitted model: cells per time of day ("all": pooled) and width bin, and what it was fitted on."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    kind: str = "towerkit-detector-errors"
    detector: dict
    width_edges_px: tuple[float, ...] = WIDTH_EDGES_PX
    min_samples: Annotated[int, Field(ge=1)] = 30
    #: time of day -> one cell (or None: too few samples) per width bin.
    cells: dict[str, tuple[ErrorCell | None, ...]]
    source: str = ""

    def cell(self, time_of_day: str, width_px: float) -> ErrorCell | None:
        return self.cells_for(time_of_day)[int(width_bins(self.width_edges_px, np.array([width_px]))[0])]

    def cells_for(self, time_of_day: str) -> tuple[ErrorCell | None, ...]:
        """One cell per width bin for this time of day, each falling back to every time's when it has none."""
        own = self.cells.get(time_of_day) or (None,) * (len(self.width_edges_px) - 1)
        pooled = self.cells.get("all") or (None,) * (len(self.width_edges_px) - 1)
        return tuple(c if c is not None else p for c, p in zip(own, pooled))

    def noise_for(self, time_of_day: str, fallback: NoiseConfig = NoiseConfig()) -> "FittedNoise":
        return FittedNoise(self, time_of_day, fallback)


def width_bins(edges_px: Sequence[float], widths_px: np.ndarray) -> np.ndarray:
    """(N,) the width bin of each width (below the first edge: the first bin, beyond the last: the last)."""
    return np.clip(np.searchsorted(edges_px, np.nan_to_num(widths_px), side="right") - 1, 0, len(edges_px) - 2)


def _cell(truth: np.ndarray, chosen: np.ndarray, visible: np.ndarray, min_samples: int) -> ErrorCell | None:
    has = np.isfinite(chosen).all(axis=1)
    distance = np.linalg.norm(np.where(has[:, None], chosen[:, :2] - truth[:, :2], np.inf), axis=1)
    on = visible & has & (distance <= gate_px(truth, MIN_GATE_PX))
    n_visible = int(visible.sum())
    if on.sum() < min_samples:
        return None
    offset = chosen[on, :2] - truth[on, :2]
    relative = chosen[on, 2:] / truth[on, 2:] - 1.0
    return ErrorCell(n_visible=n_visible, n_pairs=int(on.sum()), recall=float(on.sum() / max(n_visible, 1)),
                     centre_mean_px=tuple(offset.mean(axis=0)), centre_std_px=tuple(offset.std(axis=0, ddof=1)),
                     size_rel_mean=tuple(relative.mean(axis=0)), size_rel_std=tuple(relative.std(axis=0, ddof=1)))


def fit_errors(truth_xywh: np.ndarray, chosen_xywh: np.ndarray, visible: np.ndarray, time_of_day: Sequence[str],
               detector: dict, source: str = "", min_samples: int = 30,
               width_edges_px: tuple[float, ...] = WIDTH_EDGES_PX) -> FittedErrors:
    """The model from per-frame pairs: true boxes (F, 4), the detector's chosen box (F, 4; NaN: none), visible (F,)
    and the time of day of each frame."""
    truth = np.asarray(truth_xywh, np.float64)
    chosen = np.asarray(chosen_xywh, np.float64)
    visible = np.asarray(visible, bool) & np.isfinite(truth).all(axis=1)
    tod = np.asarray(time_of_day, dtype=object)
    index = width_bins(width_edges_px, truth[:, 2])
    cells: dict[str, tuple[ErrorCell | None, ...]] = {}
    for key in ["all", *sorted(set(tod.tolist()))]:
        rows = np.ones(len(tod), bool) if key == "all" else tod == key
        cells[key] = tuple(_cell(truth[rows & (index == k)], chosen[rows & (index == k)], visible[rows & (index == k)],
                                 min_samples) for k in range(len(width_edges_px) - 1))
    return FittedErrors(detector=detector, width_edges_px=width_edges_px, min_samples=min_samples, cells=cells,
                        source=source)


class FittedNoise:
    """Draws detections from the fitted cells of one time of day (the `DetectorNoise.observe` interface)."""

    def __init__(self, model: FittedErrors, time_of_day: str, fallback: NoiseConfig = NoiseConfig()) -> None:
        from towerkit.detect.noise import DetectorNoise

        self.model, self.time_of_day = model, time_of_day
        self.fallback = DetectorNoise(fallback)
        cells = model.cells_for(time_of_day)
        #: Per width bin: whether it has a cell, and its recall, centre mean / std and size mean / std (zeros if none).
        self._has = np.array([c is not None for c in cells])
        def column(get) -> np.ndarray:
            return np.array([get(c) if c is not None else np.zeros(2) for c in cells], np.float64)
        self._recall = np.array([c.recall if c is not None else 0.0 for c in cells])
        self._centre_mean, self._centre_std = column(lambda c: c.centre_mean_px), column(lambda c: c.centre_std_px)
        self._size_mean, self._size_std = column(lambda c: c.size_rel_mean), column(lambda c: c.size_rel_std)

    def observe(self, true_xywh: np.ndarray, visible: np.ndarray, image_size_px: tuple[int, int],
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """As `DetectorNoise.observe`: the same draws per row whatever its visibility; cells without data use the
        default noise model's draw for that row."""
        boxes = np.asarray(true_xywh, np.float64).reshape(-1, 4)
        n = len(boxes)
        centre, size, draw = rng.normal(size=(n, 2)), rng.normal(size=(n, 2)), rng.random(n)
        detected, noisy = self.fallback.observe(boxes, visible, image_size_px, rng)
        k = width_bins(self.model.width_edges_px, boxes[:, 2])
        fitted = np.asarray(visible, bool) & np.isfinite(boxes).all(axis=1) & self._has[k]
        found = fitted & (draw < self._recall[k])
        detected[fitted] = found[fitted]
        noisy[fitted & ~found] = np.nan
        noisy[found, :2] = boxes[found, :2] + self._centre_mean[k[found]] + centre[found] * self._centre_std[k[found]]
        relative = self._size_mean[k[found]] + size[found] * self._size_std[k[found]]
        noisy[found, 2:] = np.maximum(boxes[found, 2:] * (1.0 + relative), 1.0)
        return detected, noisy


def read_fitted_errors(path: Path) -> FittedErrors:
    """A fitted model from its JSON file (DataError naming the file and the first problem)."""
    import json

    from pydantic import ValidationError

    from towerkit.errors import DataError

    try:
        return FittedErrors.model_validate(json.loads(path.read_text(encoding="utf-8")))
    except FileNotFoundError:
        raise DataError(f"{path}: no such file (make one with `towerkit detect-errors fit`)") from None
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: not JSON ({exc.msg}, line {exc.lineno})") from None
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "(top level)"
        raise DataError(f"{path}: {where}: {first['msg']}") from None


__all__ = ["ErrorCell", "FittedErrors", "FittedNoise", "WIDTH_EDGES_PX", "fit_errors", "read_fitted_errors", "width_bins"]
