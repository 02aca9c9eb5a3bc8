"""Box-scale sensitivity (issue 12 item 5): the same model scored on the test frames with every detected box scaled
in width, or in height, by a few per cent (0.95 / 0.97 / 1.03 / 1.05), against its error on the boxes as given.

A detector draws its boxes a little differently from the simulator's tight silhouette, and the width is the range:
a box 5 % wide reads about 5 % near by wingspan alone. The table says, per distance bin, how much of that reaches
the position, for the learned model and the geometric baseline, and (when a per-camera correction was fitted,
towerkit.evaluate.box_scale_fit) what is left after it. Only detected boxes change; centres are kept.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

from towerkit.evaluate.accuracy import MethodMetrics
from towerkit.evaluate.samples import EvalSet
from towerkit.geo.bins import bin_title

#: The scale factors of issue 12 item 5.
SCALE_FACTORS: tuple[float, ...] = (0.95, 0.97, 1.03, 1.05)
Axis = Literal["width", "height"]
AXES: tuple[Axis, ...] = ("width", "height")
#: The issue's limit: at +-5 % width no bin worse than this times the nominal error.
RATIO_LIMIT = 2.0
CHECK_FACTORS: tuple[float, ...] = (0.95, 1.05)


def scaled_set(samples: EvalSet, axis: Axis, factor: float) -> EvalSet:
    """The same frames with every detected box's width (or height) multiplied by `factor`, all cameras."""
    boxes = np.array(samples.boxes_px, dtype=np.float64)
    boxes[..., 2 if axis == "width" else 3] *= factor
    return samples.with_detections(boxes, samples.detected)


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class ScaleBin(_Frozen):
    """One distance bin of one condition: mean Euclidean error (m) and its ratio to the same method's nominal."""

    label: str
    n: int
    mean_m: float | None
    nominal_m: float | None
    ratio_to_nominal: float | None


class ScaleRow(_Frozen):
    """One method under one box scale; `corrected`: with the fitted per-camera correction (`correction`)."""

    method: str
    axis: Axis
    factor: float
    corrected: bool = False
    bins: tuple[ScaleBin, ...]
    overall_m: float | None
    #: Every bin within RATIO_LIMIT x nominal (None when a bin has no frames).
    within_limit: bool | None
    #: camera id -> (width, height) factors applied before the model (the fit's result), when corrected.
    correction: dict[str, tuple[float, float]] | None = None
    #: The fit's objective (mean Euclidean, m, on the calibration stretch) before and after the correction.
    calibration_m: tuple[float, float] | None = None


class BoxScaleReport(_Frozen):
    """metrics.json `box_scale`: nominal rows, each scaled condition before (and after) the correction, checks."""

    factors: tuple[float, ...] = SCALE_FACTORS
    axes: tuple[str, ...] = AXES
    ratio_limit: float = RATIO_LIMIT
    nominal: dict[str, tuple[ScaleBin, ...]]
    rows: tuple[ScaleRow, ...]
    #: Where the correction was fitted (None: no correction fitted).
    calibration: str | None = None
    #: The done-when check per method and state ('before' / 'after'): at 0.95 and 1.05 width every bin within
    #: ratio_limit x nominal.
    width_5pct_within_limit: dict[str, bool | None] = {}
    seconds: float = 0.0

    def row(self, method: str, axis: str, factor: float, corrected: bool = False) -> ScaleRow | None:
        return next((r for r in self.rows if r.method == method and r.axis == axis
                     and abs(r.factor - factor) < 1e-9 and r.corrected == corrected), None)


def scale_bins(metrics: MethodMetrics, nominal: MethodMetrics | None) -> tuple[ScaleBin, ...]:
    out = []
    for k, g in enumerate(metrics.by_distance):
        ref = nominal.by_distance[k].euclidean_m.mean if nominal is not None else g.euclidean_m.mean
        mean = g.euclidean_m.mean
        ratio = None if mean is None or not ref else mean / ref
        out.append(ScaleBin(label=g.label, n=g.n, mean_m=mean, nominal_m=ref, ratio_to_nominal=ratio))
    return tuple(out)


def scale_row(method: str, axis: Axis, factor: float, metrics: MethodMetrics, nominal: MethodMetrics,
              ratio_limit: float = RATIO_LIMIT, **extra: object) -> ScaleRow:
    """A condition's row: its bins against `nominal`, and whether every bin stays within `ratio_limit`."""
    bins = scale_bins(metrics, nominal)
    ratios = [b.ratio_to_nominal for b in bins if b.n]
    within = None if any(r is None for r in ratios) else all(r <= ratio_limit for r in ratios)  # type: ignore[operator]
    return ScaleRow(method=method, axis=axis, factor=factor, bins=bins, overall_m=metrics.overall.euclidean_m.mean,
                    within_limit=within, **extra)  # type: ignore[arg-type]


#: Scores one method on a set of frames (its name, the frames) -> its metrics.
Scorer = Callable[[EvalSet], MethodMetrics]


def sensitivity_rows(scorers: Mapping[str, Scorer], nominal: Mapping[str, MethodMetrics], samples: EvalSet,
                     factors: Sequence[float] = SCALE_FACTORS, axes: Sequence[Axis] = AXES,
                     progress: Callable[[str], None] | None = None) -> list[ScaleRow]:
    """Every method of `scorers` on the test frames scaled by each factor on each axis (the 'before' rows)."""
    rows = []
    for axis in axes:
        for factor in factors:
            scaled = scaled_set(samples, axis, factor)
            for name, scorer in scorers.items():
                if progress is not None:
                    progress(f"box scale: {name}, {axis} x{factor:g}")
                rows.append(scale_row(name, axis, factor, scorer(scaled), nominal[name]))
    return rows


def width_checks(rows: Sequence[ScaleRow], factors: Sequence[float] = CHECK_FACTORS) -> dict[str, bool | None]:
    """'<method> (before|after)' -> every bin within the limit at each check factor of width (None: not scored)."""
    out: dict[str, bool | None] = {}
    for method in dict.fromkeys(r.method for r in rows):
        for corrected in (False, True):
            picked = [r for r in rows if r.method == method and r.corrected == corrected and r.axis == "width"
                      and any(abs(r.factor - f) < 1e-9 for f in factors)]
            if len(picked) == len(factors):
                values = [r.within_limit for r in picked]
                out[f"{method} ({'after' if corrected else 'before'})"] = (
                    None if any(v is None for v in values) else all(values))  # type: ignore[arg-type]
    return out


def _fmt(value: float | None, digits: int = 1) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


NOTE = (
    "Every detected test box scaled in width (or height) by the factor, all cameras, same model (issue 12 item 5). "
    "Cells: mean Euclidean error (m) and (x ratio to the same method's nominal error). 'corrected': the per-camera "
    "box-scale correction fitted through the frozen model on a short stretch of scaled data with truth "
    "(`towerkit camera box-scale`), then scored on the test frames. Check: at 0.95 and 1.05 width no bin worse than "
    "{limit:g}x nominal."
)


def box_scale_section(report: BoxScaleReport | None) -> list[str]:
    """The report.md section of the sensitivity table (empty without one)."""
    if report is None:
        return []
    labels = [b.label for b in next(iter(report.nominal.values()), ())]
    head = ["method", "boxes"] + [bin_title(label) for label in labels] + ["all", f"<= {report.ratio_limit:g}x"]
    mark = {True: "yes", False: "**no**", None: "-"}
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for method, bins in report.nominal.items():
        lines.append("| " + " | ".join([method, "nominal"] + [_fmt(b.mean_m) for b in bins] + ["", ""]) + " |")
    for r in report.rows:
        state = f"{r.axis} x{r.factor:g}" + (", corrected" if r.corrected else "")
        cells = [f"{_fmt(b.mean_m)} (x{_fmt(b.ratio_to_nominal, 2)})" for b in r.bins]
        lines.append("| " + " | ".join([r.method, state] + cells + [_fmt(r.overall_m), mark[r.within_limit]]) + " |")
    out = ["## Box-scale sensitivity", "", NOTE.format(limit=report.ratio_limit), "", *lines, ""]
    out += [f"- {name}: {mark[v]}" for name, v in report.width_5pct_within_limit.items()]
    if report.calibration:
        out.append(f"- correction fitted on: {report.calibration}")
    for r in report.rows:
        if r.corrected and r.correction:
            factors = ", ".join(f"{c} w x{w:.3f} h x{h:.3f}" for c, (w, h) in r.correction.items())
            fit = f" (calibration mean {r.calibration_m[0]:.1f} -> {r.calibration_m[1]:.1f} m)" if r.calibration_m else ""
            out.append(f"- {r.method}, {r.axis} x{r.factor:g}: fitted {factors}{fit}")
    return out + [""]
