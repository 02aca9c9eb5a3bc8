"""The video Table II (issue 12 items 1 and 4): the reference model on boxes a detector found in rendered frames, and
the oracle on the same frames, per distance bin; the detector's box errors against the renderer's truth.

Rows (metrics.json `video.rows[]`): the bundle's detector per frame, the same through the causal track filter, the
oracle per frame (the renderer's truth boxes through the box-level noise model the model learnt from) and the oracle
through the filter. Every row is scored on every rendered frame-set of the test approaches: `frame_sets` per bin,
`located` the frame-sets with a position, `detection_rate` their ratio; the error summaries are over the located
ones (as Table II's are over frames with a detection). The oracle isolates the estimator's own error: the gap
between the detector's row and the oracle's is what the detector's boxes cost.

Box errors (`video.box_errors[]`): per bin of true distance (pooled over cameras, then per camera and per time of
day), the chosen box of each visible frame against the true box: on the aircraft when its centre is within the match
gate of `towerkit.detect.scores` (max(3 px, half the true box's longer side)), then centre error and the width and
height error (detected - true: bias as mean and median, spread as std).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

from towerkit.detect.scores import gate_px
from towerkit.evaluate.accuracy import MethodResult
from towerkit.evaluate.samples import EvalSet
from towerkit.evaluate.stats import BIN_EDGES_NM, Summary, bin_labels, bin_title, distance_bin_index

#: The gate's floor (px), as `towerkit detect-eval` scores.
MIN_GATE_PX = 3.0
#: The done-when ratio of issue 12: the video path per frame within this of the box-level path, every bin.
BOX_LEVEL_RATIO = 1.5


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class VideoBin(_Frozen):
    """One distance bin of one row: frame-sets rendered, located, and the errors of the located ones (m)."""

    label: str
    frame_sets: int
    located: int
    detection_rate: float | None
    euclidean_m: Summary
    along_abs_m: Summary
    cross_abs_m: Summary
    #: Signed along-track error (positive: placed nearer touchdown): a box too wide reads near.
    along_m: Summary


#: How a row's positions were made from the boxes: the per-frame estimator, the causal track filter over it, or the
#: box EKF seeded by it (both temporal: `tracked`).
VideoMethod = Literal["per frame", "track filter", "box EKF"]


class VideoRow(_Frozen):
    """One method on the rendered frames: `detector` the stage that gave the boxes, `method` what made positions of
    them (`tracked`: a temporal method, not the paper's per-frame one)."""

    name: str
    detector: str
    tracked: bool
    method: VideoMethod = "per frame"
    bins: tuple[VideoBin, ...]
    overall: VideoBin


class BoxErrorBin(_Frozen):
    """The chosen boxes of one detector against the renderer's truth in one bin (px; `camera` / `time_of_day`
    'all' when pooled)."""

    detector: str
    camera: str
    time_of_day: str
    label: str
    visible: int
    chosen: int
    on_aircraft: int
    recall: float | None
    #: Chosen boxes not on the aircraft (visible frames or not).
    false_chosen: int
    true_width_median_px: float | None
    centre_err_median_px: float | None
    centre_err_p95_px: float | None
    width_bias_mean_px: float | None
    width_bias_median_px: float | None
    width_std_px: float | None
    height_bias_mean_px: float | None
    height_bias_median_px: float | None
    height_std_px: float | None


class StreamStat(_Frozen):
    """One (scenario, camera) stream: frames, whether it came from the cache, its seconds per part (wall clock in
    its worker) and its CPU seconds per part (`cpu_s`)."""

    scenario_id: str
    camera_id: str
    time_of_day: str
    frames: int
    cached: bool
    render_s: float
    detect_s: float
    oracle_s: float
    cpu_s: dict[str, float] = {}
    passes: dict[str, int] = {}


class VideoReport(_Frozen):
    """metrics.json `video`: the rows, the box-level rows of the same run beside them, box errors, streams, times."""

    status: Literal["scored", "skipped"] = "scored"
    reason: str = ""
    detector: dict = {}
    oracle: dict = {}
    #: Which frames were rendered (all at the cameras' rate, or the configured stretch).
    frames: str = ""
    scenarios: tuple[str, ...] = ()
    cameras: tuple[str, ...] = ()
    labels: tuple[str, ...] = ()
    rows: tuple[VideoRow, ...] = ()
    #: Box-level method -> mean Euclidean per bin (labels order), from the same report's nominal rows.
    box_level: dict[str, tuple[float | None, ...]] = {}
    box_errors: tuple[BoxErrorBin, ...] = ()
    streams: tuple[StreamStat, ...] = ()
    #: Stage seconds: render / detect / oracle (wall clock in the workers, summed over streams; `*_cpu` the same
    #: parts' CPU time), streams_wall (the pool), estimate, track, score, total (wall clock).
    seconds: dict[str, float] = {}
    workers: int = 1
    #: 1-minute load average of the machine when the stage started and ended.
    load_average: tuple[float, float] | None = None
    notes: tuple[str, ...] = ()

    def row(self, name: str) -> VideoRow | None:
        return next((r for r in self.rows if r.name == name), None)

    def box_error(self, detector: str, label: str, camera: str = "all", time_of_day: str = "all") -> BoxErrorBin | None:
        return next((b for b in self.box_errors if (b.detector, b.label, b.camera, b.time_of_day)
                     == (detector, label, camera, time_of_day)), None)


def _bin(label: str, result: MethodResult, rows: np.ndarray) -> VideoBin:
    e = result.errors
    located = rows & e.predicted
    n = int(rows.sum())
    return VideoBin(label=label, frame_sets=n, located=int(located.sum()),
                    detection_rate=None if n == 0 else float(located.sum() / n),
                    euclidean_m=Summary.of(e.euclidean_m[located]), along_abs_m=Summary.of(np.abs(e.along_m[located])),
                    cross_abs_m=Summary.of(np.abs(e.cross_m[located])), along_m=Summary.of(e.along_m[located]))


def video_row(name: str, detector: str, method: VideoMethod, result: MethodResult, samples: EvalSet) -> VideoRow:
    """A row from a method's result on every rendered frame-set (`samples`, frames without a box included)."""
    index = distance_bin_index(samples.dtt_nm, BIN_EDGES_NM)
    bins = tuple(_bin(label, result, index == k) for k, label in enumerate(bin_labels(BIN_EDGES_NM)))
    return VideoRow(name=name, detector=detector, tracked=method != "per frame", method=method, bins=bins,
                    overall=_bin("all", result, np.ones(len(samples), bool)))


def _stat(values: np.ndarray, kind: str) -> float | None:
    if values.size == 0 or (kind == "std" and values.size < 2):
        return None
    if kind == "mean":
        return float(values.mean())
    if kind == "median":
        return float(np.median(values))
    if kind == "p95":
        return float(np.percentile(values, 95.0))
    return float(values.std(ddof=1))


def _box_bin(detector: str, camera: str, time_of_day: str, label: str, truth: np.ndarray, visible: np.ndarray,
             chosen: np.ndarray) -> BoxErrorBin:
    has = np.isfinite(chosen).all(axis=1)
    finite_truth = np.isfinite(truth).all(axis=1)
    distance = np.linalg.norm(np.where(has[:, None], chosen[:, :2], 0.0) - np.where(finite_truth[:, None], truth[:, :2], 0.0),
                              axis=1)
    gate = np.where(finite_truth, gate_px(np.where(finite_truth[:, None], truth, 0.0), MIN_GATE_PX), 0.0)
    on = has & visible & finite_truth & (distance <= gate)
    size = chosen[on, 2:] - truth[on, 2:]
    n_visible = int(visible.sum())
    return BoxErrorBin(
        detector=detector, camera=camera, time_of_day=time_of_day, label=label, visible=n_visible,
        chosen=int((has & visible).sum()), on_aircraft=int(on.sum()),
        recall=None if n_visible == 0 else float(on.sum() / n_visible), false_chosen=int((has & ~on).sum()),
        true_width_median_px=_stat(truth[visible & finite_truth, 2], "median"),
        centre_err_median_px=_stat(distance[on], "median"), centre_err_p95_px=_stat(distance[on], "p95"),
        width_bias_mean_px=_stat(size[:, 0], "mean"), width_bias_median_px=_stat(size[:, 0], "median"),
        width_std_px=_stat(size[:, 0], "std"), height_bias_mean_px=_stat(size[:, 1], "mean"),
        height_bias_median_px=_stat(size[:, 1], "median"), height_std_px=_stat(size[:, 1], "std"),
    )


def box_error_bins(detector: str, camera: np.ndarray, time_of_day: np.ndarray, dtt_nm: np.ndarray, truth: np.ndarray,
                   visible: np.ndarray, chosen: np.ndarray) -> list[BoxErrorBin]:
    """Per bin: pooled over cameras and times, then per camera, then per time of day (flat arrays over every frame
    of every stream: camera id, time of day, true distance, true box (F, 4), visible, chosen box (F, 4) or NaN)."""
    index = distance_bin_index(np.asarray(dtt_nm, np.float64), BIN_EDGES_NM)
    truth, chosen, visible = np.asarray(truth, np.float64), np.asarray(chosen, np.float64), np.asarray(visible, bool)
    groups: list[tuple[str, str, np.ndarray]] = [("all", "all", np.ones(len(index), bool))]
    groups += [(c, "all", camera == c) for c in sorted(set(camera.tolist()))]
    groups += [("all", t, time_of_day == t) for t in sorted(set(time_of_day.tolist()))]
    out = []
    for cam, tod, rows in groups:
        for k, label in enumerate(bin_labels(BIN_EDGES_NM)):
            pick = rows & (index == k)
            out.append(_box_bin(detector, cam, tod, label, truth[pick], visible[pick], chosen[pick]))
    return out


def box_level_means(methods: Sequence[object], names: Sequence[str]) -> dict[str, tuple[float | None, ...]]:
    """Mean Euclidean per bin of the named box-level methods (MethodMetrics of a report's `nominal`)."""
    out = {}
    for m in methods:
        if getattr(m, "method", None) in names:
            out[m.method] = tuple(g.euclidean_m.mean for g in m.by_distance)  # type: ignore[attr-defined]
    return out


def miss_notes(rows: Sequence[VideoRow], box_level: Sequence[float | None], box_errors: Sequence[BoxErrorBin],
               detector: str, size_sigma_px: float, size_sigma_frac: float) -> list[str]:
    """One line per bin where the detector's per-frame mean is over BOX_LEVEL_RATIO x the box-level mean: by how
    much, the oracle's mean on the same frames (the estimator's share), and the bin's box errors beside the noise
    model the estimator learnt (unbiased sizes, sigma `size_sigma_px` + `size_sigma_frac` x size)."""
    per_frame = next((r for r in rows if r.detector == detector and not r.tracked), None)
    oracle = next((r for r in rows if r.detector == "oracle" and not r.tracked), None)
    if per_frame is None:
        return []
    out = []
    for k, b in enumerate(per_frame.bins):
        ref = box_level[k] if k < len(box_level) else None
        mean = b.euclidean_m.mean
        if mean is None or not ref or mean <= BOX_LEVEL_RATIO * ref:
            continue
        box = next((e for e in box_errors if (e.detector, e.label, e.camera, e.time_of_day) == (detector, b.label, "all", "all")), None)
        o = None if oracle is None else oracle.bins[k].euclidean_m.mean
        text = (f"{bin_title(b.label)}: {detector} per frame {mean:.1f} m against {ref:.1f} m box level "
                f"({mean / ref:.2f}x, {BOX_LEVEL_RATIO:g}x allowed); the oracle on the same frames {_f(o)} m")
        if box is not None and box.true_width_median_px is not None:
            sigma = size_sigma_px + size_sigma_frac * box.true_width_median_px
            text += (f"; {detector} boxes: width {_f(box.width_bias_median_px, 2, True)} px median "
                     f"(std {_f(box.width_std_px, 2)}), height {_f(box.height_bias_median_px, 2, True)} px "
                     f"(std {_f(box.height_std_px, 2)}), centre {_f(box.centre_err_median_px, 2)} px, recall "
                     f"{_f(box.recall, 3)}, against the unbiased +-{sigma:.2f} px width the model learnt "
                     f"(true width {box.true_width_median_px:.1f} px); along-track bias {_f(b.along_m.mean, 1, True)} m")
        out.append(text)
    return out


def _f(value: float | None, digits: int = 1, signed: bool = False) -> str:
    if value is None:
        return "-"
    return f"{value:+.{digits}f}" if signed else f"{value:.{digits}f}"


def _table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head), *("| " + " | ".join(r) + " |" for r in rows)]


NOTE = (
    "{n} test approach(es) rendered for {cameras} ({frames}) and run through the detection stage of "
    "`towerkit run` (detector `{detector}`, mode {mode}: running mean, ROI, box selection), then the reference "
    "model per frame-set, the causal track filter (sigma table from the run's validation metrics) and (when on) the box EKF "
    "seeded by it. The oracle "
    "reads the renderer's true boxes through the box-level noise model the model was trained on, on the same frames: "
    "its row is the estimator's own error, the gap to the detector's row is what the detector's boxes cost. Errors "
    "(m) are over the located frame-sets; rate = frame-sets with a position / frame-sets rendered."
)


def video_section(report: VideoReport | None) -> list[str]:
    """report.md's "Video Table II" section (empty without the stage)."""
    if report is None:
        return []
    out = ["## Video Table II (rendered frames, a real detector)", ""]
    if report.status == "skipped":
        return out + [f"Not run: {report.reason}", ""]
    mode = report.detector.get("mode", "?")
    out += [NOTE.format(n=len(report.scenarios), cameras=", ".join(report.cameras), frames=report.frames,
                        detector=report.detector.get("backend", "?"), mode=mode), ""]
    titles = [bin_title(label) for label in report.labels]
    rows = [[r.name] + [f"{_f(b.euclidean_m.mean)} ({_f(b.detection_rate, 3)})" for b in r.bins]
            + [f"{_f(r.overall.euclidean_m.mean)} ({_f(r.overall.detection_rate, 3)})"] for r in report.rows]
    rows += [[f"box level: {name}"] + [_f(v) for v in means] + [""] for name, means in report.box_level.items()]
    out += ["Mean Euclidean error (m) per bin, (detection rate):", ""]
    out += _table(["method", *titles, "all"], rows) + [""]
    for r in report.rows:
        out += [f"{r.name}:", ""]
        out += _table(["bin", "frame-sets", "located", "rate", "Euclidean mean ± std", "median", "p95", "|along|",
                       "|cross|", "along (signed)"],
                      [[bin_title(b.label) if b.label != "all" else "all", str(b.frame_sets), str(b.located),
                        _f(b.detection_rate, 3), b.euclidean_m.mean_pm_std(1), _f(b.euclidean_m.median),
                        _f(b.euclidean_m.p95), _f(b.along_abs_m.mean), _f(b.cross_abs_m.mean),
                        _f(b.along_m.mean, 1, True)] for b in (*r.bins, r.overall)]) + [""]
    out += ["Detector boxes against the renderer's truth (both cameras pooled; px, detected - true; bias mean / "
            "median, spread std):", ""]
    head = ["detector", "bin", "visible", "on aircraft", "false chosen", "true w (median)", "centre median / p95",
            "width bias", "width std", "height bias", "height std"]
    pooled = [b for b in report.box_errors if b.camera == "all" and b.time_of_day == "all"]
    out += _table(head, [[b.detector, bin_title(b.label), str(b.visible), _f(b.recall, 3), str(b.false_chosen),
                          _f(b.true_width_median_px), f"{_f(b.centre_err_median_px, 2)} / {_f(b.centre_err_p95_px, 2)}",
                          f"{_f(b.width_bias_mean_px, 2, True)} / {_f(b.width_bias_median_px, 2, True)}",
                          _f(b.width_std_px, 2), f"{_f(b.height_bias_mean_px, 2, True)} / "
                          f"{_f(b.height_bias_median_px, 2, True)}", _f(b.height_std_px, 2)] for b in pooled]) + [""]
    detector = report.detector.get("backend", "?")
    by_time = [b for b in report.box_errors if b.detector == detector and b.camera == "all" and b.time_of_day != "all"]
    if by_time:
        times = sorted({b.time_of_day for b in by_time})
        out += [f"{detector}: median width error (px) per time of day and bin (recall):", ""]
        out += _table(["time", *titles], [[t] + [f"{_f(b.width_bias_median_px, 2, True)} ({_f(b.recall, 2)})"
                                                  for b in by_time if b.time_of_day == t] for t in times]) + [""]
    seconds = ", ".join(f"{k} {v:.1f}" for k, v in report.seconds.items())
    cached = sum(s.cached for s in report.streams)
    load = "" if report.load_average is None else \
        f"; load average {report.load_average[0]:.2f} at the start, {report.load_average[1]:.2f} at the end"
    out += [f"- stage seconds ({report.workers} worker process(es), {len(report.streams)} streams, {cached} from the "
            f"cache{load}): {seconds}"]
    out += [f"- {note}" for note in report.notes]
    return out + [""]


__all__ = ["BOX_LEVEL_RATIO", "BoxErrorBin", "StreamStat", "VideoBin", "VideoReport", "VideoRow", "box_error_bins",
           "box_level_means", "miss_notes", "video_row", "video_section"]
