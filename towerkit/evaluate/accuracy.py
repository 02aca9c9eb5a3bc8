"""Position errors and the paper's metrics (Table II, MAPE), resolved in the runway frame (docs/CONVENTIONS.md sections 3, 6).

Every method predicts runway-frame metres (S, 2: along, cross) or (S, 3: with up); `score` converts them to WGS84
once (`RunwayFrame.runway_to_geodetic`) for the latitude/longitude columns, the Euclidean error and MAPE. Per frame,
prediction minus truth:
- latitude / longitude error in 1e-5 degrees (signed; Table II reports their mean +- std);
- along-track and cross-track error in metres: the predicted runway metres minus the true position in the runway
  frame (`RunwayFrame.geodetic_to_runway` of the true latitude/longitude: exact geodesic azimuthal-equidistant frame
  at the threshold). They are signed (positive along = predicted further down the landing direction, i.e. closer
  to touchdown; positive cross = predicted right of the truth). Table II and the distance-bin summaries use their
  absolute values, as the paper does (its along/cross means are positive); the signed values are kept as bias rows;
- Euclidean error: horizontal geodesic distance between predicted and true latitude/longitude (pyproj Geod.inv);
- height error (signed; summaries of |.|) when the method predicts height.
MAPE of latitude and longitude as the paper defines it: mean(|pred - true| / |true|) * 100, per coordinate.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict

from towerkit.evaluate.samples import EvalSet
from towerkit.evaluate.stats import BIN_EDGES_NM, Summary, bin_labels, distance_bin_index, label_of_bin
from towerkit.geo import RunwayFrame, geodesic_inverse

DEG_TO_1E5 = 1e5


def mape_pct(pred: np.ndarray, truth: np.ndarray) -> float | None:
    """Mean absolute percentage error: mean(|pred - truth| / |truth|) * 100 over finite pairs (truth != 0)."""
    p, t = np.asarray(pred, np.float64), np.asarray(truth, np.float64)
    ok = np.isfinite(p) & np.isfinite(t) & (np.abs(t) > 0.0)
    if not ok.any():
        return None
    return float(np.mean(np.abs(p[ok] - t[ok]) / np.abs(t[ok])) * 100.0)


@dataclass(frozen=True)
class PositionErrors:
    """Per-frame errors (S,), prediction minus truth; NaN where the method made no prediction."""

    lat_1e5deg: np.ndarray
    lon_1e5deg: np.ndarray
    along_m: np.ndarray
    cross_m: np.ndarray
    euclidean_m: np.ndarray
    up_m: np.ndarray | None
    dtt_nm: np.ndarray

    @property
    def predicted(self) -> np.ndarray:
        """(S,) frames with a prediction."""
        return np.isfinite(self.euclidean_m)

    def values(self, name: str) -> np.ndarray | None:
        """The error array a summary row is built from ('along_abs_m' -> |along|, ...)."""
        if name.endswith("_abs_m"):
            raw = getattr(self, name.replace("_abs_m", "_m"))
            return None if raw is None else np.abs(raw)
        return getattr(self, name)


def predicted_geodetic(
    frame: RunwayFrame, pred_runway_m: np.ndarray, true_up_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The report's one conversion of a method's runway metres (S, D) to (lat_deg, lon_deg, h_ell_m or None); NaN
    where there is no prediction. Without an up column the true height is used (lat/lon do not depend on it)."""
    pred = np.asarray(pred_runway_m, np.float64)
    ok = np.isfinite(pred).all(axis=1)
    safe = np.where(ok[:, None], pred, 0.0)
    with_height = pred.shape[1] > 2
    up = safe[:, 2] if with_height else np.asarray(true_up_m, np.float64)
    lat, lon, h = (np.where(ok, v, np.nan) for v in frame.runway_to_geodetic(safe[:, 0], safe[:, 1], up))
    return lat, lon, h if with_height else None


def position_errors(
    frame: RunwayFrame,
    true_lat_deg: np.ndarray,
    true_lon_deg: np.ndarray,
    true_h_ell_m: np.ndarray,
    pred_runway_m: np.ndarray,
    pred_lat_deg: np.ndarray,
    pred_lon_deg: np.ndarray,
) -> PositionErrors:
    """Errors of predicted runway metres (S, D) and their latitude/longitude (`predicted_geodetic`) against the
    truth (see the module docstring for each definition)."""
    t_lat, t_lon, t_h = (np.asarray(v, np.float64) for v in (true_lat_deg, true_lon_deg, true_h_ell_m))
    pred = np.asarray(pred_runway_m, np.float64)
    p_lat, p_lon = np.asarray(pred_lat_deg, np.float64), np.asarray(pred_lon_deg, np.float64)
    ok = np.isfinite(pred).all(axis=1) & np.isfinite(p_lat) & np.isfinite(p_lon)
    safe_lat, safe_lon = np.where(ok, p_lat, t_lat), np.where(ok, p_lon, t_lon)
    t_along, t_cross, t_up = frame.geodetic_to_runway(t_lat, t_lon, t_h)
    _, distance = geodesic_inverse(t_lat, t_lon, safe_lat, safe_lon)
    nan = np.where(ok, 0.0, np.nan)
    return PositionErrors(
        lat_1e5deg=(safe_lat - t_lat) * DEG_TO_1E5 + nan,
        lon_1e5deg=(safe_lon - t_lon) * DEG_TO_1E5 + nan,
        along_m=pred[:, 0] - t_along + nan,
        cross_m=pred[:, 1] - t_cross + nan,
        euclidean_m=np.asarray(distance) + nan,
        up_m=pred[:, 2] - t_up + nan if pred.shape[1] > 2 else None,
        dtt_nm=np.asarray(frame.distance_to_touchdown_nm(t_along)),
    )


#: Summary rows of every group: (field of GroupMetrics, PositionErrors value name).
SUMMARY_FIELDS: tuple[str, ...] = (
    "lat_1e5deg", "lon_1e5deg", "along_abs_m", "cross_abs_m", "euclidean_m", "along_m", "cross_m",
)


class GroupMetrics(BaseModel):
    """Error summaries of one group of frames (a distance bin, a time of day, a camera count, or all)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    label: str
    n: int
    lat_1e5deg: Summary
    lon_1e5deg: Summary
    along_abs_m: Summary
    cross_abs_m: Summary
    euclidean_m: Summary
    along_m: Summary
    cross_m: Summary
    up_abs_m: Summary | None = None


def group_metrics(label: str, errors: PositionErrors, rows: np.ndarray) -> GroupMetrics:
    """Summaries over the frames selected by `rows` (bool (S,)) that have a prediction."""
    selected = np.asarray(rows, bool) & errors.predicted
    values = {name: Summary.of(errors.values(name)[selected]) for name in SUMMARY_FIELDS}  # type: ignore[index]
    up = None if errors.up_m is None else Summary.of(np.abs(errors.up_m[selected]))
    return GroupMetrics(label=label, n=int(selected.sum()), up_abs_m=up, **values)


class MethodMetrics(BaseModel):
    """Everything metrics.json holds about one method on one sample set."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    method: str
    description: str = ""
    n_frames: int
    n_predicted: int
    mape_lat_pct: float | None
    mape_lon_pct: float | None
    overall: GroupMetrics
    by_distance: tuple[GroupMetrics, ...]
    by_time_of_day: tuple[GroupMetrics, ...]
    by_camera_count: tuple[GroupMetrics, ...]

    def bin(self, bin_nm: float) -> GroupMetrics | None:
        """The distance-bin row whose upper edge is `bin_nm`."""
        label = label_of_bin(bin_nm)
        return next((g for g in self.by_distance if g.label == label), None)


@dataclass(frozen=True)
class MethodResult:
    """One method's predictions (runway metres (S, D) as it gave them, and their one WGS84 conversion), errors and
    summaries (`metrics`)."""

    method: str
    pred_runway_m: np.ndarray
    pred_lat_deg: np.ndarray
    pred_lon_deg: np.ndarray
    pred_h_ell_m: np.ndarray | None
    errors: PositionErrors
    metrics: MethodMetrics


def _groups(label_of: np.ndarray, order: Sequence) -> list[tuple[str, np.ndarray]]:
    return [(str(value), label_of == value) for value in order]


def score(
    method: str,
    frame: RunwayFrame,
    samples: EvalSet,
    pred_runway_m: np.ndarray,
    description: str = "",
    edges_nm: Sequence[float] = BIN_EDGES_NM,
) -> MethodResult:
    """Score runway-frame predictions (S, 2: along, cross) or (S, 3: with up) for the frames of `samples` (NaN rows:
    no prediction for that frame)."""
    pred = np.asarray(pred_runway_m, np.float64)
    if pred.ndim != 2 or pred.shape[0] != len(samples) or pred.shape[1] not in (2, 3):
        raise ValueError(f"{method}: predictions {pred.shape} do not match {len(samples)} frames (need (S, 2 or 3) metres)")
    lat, lon, h = predicted_geodetic(frame, pred, samples.runway_m[:, 2])
    errors = position_errors(frame, samples.lat_deg, samples.lon_deg, samples.h_ell_m, pred, lat, lon)
    bins = distance_bin_index(samples.dtt_nm, edges_nm)
    by_distance = [group_metrics(label, errors, bins == i) for i, label in enumerate(bin_labels(edges_nm))]
    times = sorted(set(samples.time_of_day.tolist()))
    counts = samples.n_cameras
    by_time = [group_metrics(label, errors, rows) for label, rows in _groups(samples.time_of_day, times)]
    by_count = [
        group_metrics(f"{k} camera{'s' if k != 1 else ''}", errors, counts == k)
        for k in sorted(set(counts.tolist()))
    ]
    ok = errors.predicted
    metrics = MethodMetrics(
        method=method,
        description=description,
        n_frames=len(samples),
        n_predicted=int(ok.sum()),
        mape_lat_pct=mape_pct(lat[ok], samples.lat_deg[ok]),
        mape_lon_pct=mape_pct(lon[ok], samples.lon_deg[ok]),
        overall=group_metrics("all", errors, np.ones(len(samples), bool)),
        by_distance=tuple(by_distance),
        by_time_of_day=tuple(by_time),
        by_camera_count=tuple(by_count),
    )
    return MethodResult(method, pred, lat, lon, h, errors, metrics)
