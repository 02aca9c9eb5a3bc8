"""The few accuracy figures training needs (validation, early stopping, add-camera report, config.json summary).

Errors are measured in the runway frame (docs/CONVENTIONS.md section 3): along-track and cross-track are exact geodesic
quantities of the azimuthal equidistant frame, and the Euclidean error is their horizontal norm (plus up when the
model predicts height). The full evaluation (Table II, baselines, bound) lives in `towerkit.evaluate`.
"""

from __future__ import annotations

import numpy as np

from towerkit.geo.bins import BIN_EDGES_NM


def mape_pct(pred: np.ndarray, truth: np.ndarray) -> float:
    """Mean absolute percentage error, as the paper's Fig. 7 (of latitude or longitude in degrees)."""
    truth = np.asarray(truth, dtype=np.float64)
    safe = np.where(np.abs(truth) > 1e-12, np.abs(truth), np.nan)
    return float(np.nanmean(np.abs(np.asarray(pred, dtype=np.float64) - truth) / safe) * 100.0)


def position_errors(pred_m: np.ndarray, truth_m: np.ndarray) -> dict[str, np.ndarray]:
    """(S, O) predicted and (S, >= O) true runway-frame metres -> per-sample along, cross, (up,) euclidean errors.

    Signed errors are prediction minus truth."""
    pred = np.asarray(pred_m, dtype=np.float64)
    truth = np.asarray(truth_m, dtype=np.float64)[:, : pred.shape[1]]
    diff = pred - truth
    out = {"along_m": diff[:, 0], "cross_m": diff[:, 1], "euclidean_m": np.linalg.norm(diff, axis=1)}
    if pred.shape[1] > 2:
        out["up_m"] = diff[:, 2]
    return out


def summarise(pred_m: np.ndarray, truth_m: np.ndarray, dtt_nm: np.ndarray) -> dict:
    """Mean/median/p95 Euclidean error overall and mean +- std along, cross, Euclidean per distance bin."""
    errors = position_errors(pred_m, truth_m)
    euclid = errors["euclidean_m"]
    dtt = np.asarray(dtt_nm, dtype=np.float64)
    bins = []
    for low, high in zip(BIN_EDGES_NM[:-1], BIN_EDGES_NM[1:]):
        inside = (dtt > low) & (dtt <= high)
        row: dict[str, float | int] = {"bin_nm": high, "n": int(inside.sum())}
        for name in ("along_m", "cross_m", "euclidean_m"):
            values = np.abs(errors[name][inside]) if name != "euclidean_m" else euclid[inside]
            row[f"{name}_mean"] = float(values.mean()) if inside.any() else float("nan")
            row[f"{name}_std"] = float(values.std()) if inside.any() else float("nan")
        bins.append(row)
    return {
        "n": int(len(euclid)),
        "mean_error_m": float(euclid.mean()) if len(euclid) else float("nan"),
        "median_error_m": float(np.median(euclid)) if len(euclid) else float("nan"),
        "p95_error_m": float(np.percentile(euclid, 95)) if len(euclid) else float("nan"),
        "bins": bins,
    }
