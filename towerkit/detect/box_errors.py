"""Size bias of a detector's chosen boxes against truth, per distance bin: the width and height errors that drive range.

Range from a box comes mostly from its width, and a relative width error becomes about the same relative range error
(a 9 px box at 10 NM that is 1 px narrow reads about 11 % farther), so each bin reports the bias both in pixels and
relative to the true size, with a robust spread beside it (the median absolute deviation and the interquartile range:
a few boxes swallowed by noise should not hide the bias of the rest).

Rows are the boxes the detection stage chose for the aircraft (what the runtime positions from), paired with the
frame's visible true box when the chosen centre falls within `towerkit.detect.scores`' gate (max(min_gate_px, half
the true box's longer side)); a chosen box outside it is not the aircraft and is left out of the size figures.
Errors are detected minus true.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from towerkit.detect.scores import gate_px
from towerkit.geo.bins import bin_labels, bin_title, distance_bin_index

__all__ = ["SIZE_COLUMNS", "box_size_errors", "size_bias_markdown", "size_bias_table"]

#: The per-bin statistics of `size_bias_table`, for each of width (w) and height (h).
SIZE_COLUMNS = ("bias_median_px", "bias_mean_px", "mad_px", "iqr_px", "rel_median", "rel_mean", "true_median_px")


def box_size_errors(truth: pd.DataFrame, chosen_xywh: np.ndarray, min_gate_px: float = 3.0) -> pd.DataFrame:
    """One row per truth row (detect-eval truth schema, `visible` bool) whose chosen box (row-aligned (N, 4), NaN:
    none chosen) is the aircraft: the truth's columns plus `bin_nm`, `w_err_px`, `h_err_px`, `w_rel`, `h_rel`."""
    chosen = np.asarray(chosen_xywh, dtype=np.float64).reshape(-1, 4)
    if len(chosen) != len(truth):
        raise ValueError(f"{len(chosen)} chosen boxes for {len(truth)} truth rows")
    true = truth[["true_x_px", "true_y_px", "true_w_px", "true_h_px"]].to_numpy(np.float64)
    gate = gate_px(np.nan_to_num(true), min_gate_px)
    distance = np.linalg.norm(chosen[:, :2] - true[:, :2], axis=1)
    keep = truth["visible"].to_numpy(bool) & np.isfinite(distance) & (distance <= gate)
    index = distance_bin_index(truth["dtt_nm"].to_numpy(np.float64))
    labels = np.array(bin_labels() + ("",))[index]  # -1 (outside every bin) -> ""
    out = truth.loc[keep].copy()
    out["bin_nm"] = labels[keep]
    out["w_err_px"] = chosen[keep, 2] - true[keep, 2]
    out["h_err_px"] = chosen[keep, 3] - true[keep, 3]
    out["w_rel"] = out["w_err_px"] / true[keep, 2]
    out["h_rel"] = out["h_err_px"] / true[keep, 3]
    return out.reset_index(drop=True)


def _stats(errors_px: np.ndarray, relative: np.ndarray, true_px: np.ndarray) -> dict[str, float]:
    if errors_px.size == 0:
        return {name: float("nan") for name in SIZE_COLUMNS}
    median = float(np.median(errors_px))
    q25, q75 = np.percentile(errors_px, [25.0, 75.0])
    return {"bias_median_px": median, "bias_mean_px": float(np.mean(errors_px)),
            "mad_px": float(np.median(np.abs(errors_px - median))), "iqr_px": float(q75 - q25),
            "rel_median": float(np.median(relative)), "rel_mean": float(np.mean(relative)),
            "true_median_px": float(np.median(true_px))}


def size_bias_table(errors: pd.DataFrame, by: Sequence[str] = ("time",)) -> pd.DataFrame:
    """Per group of `by` (e.g. time of day) and distance bin (2-4 ... 8-10 NM, plus "all" over the group's bins),
    the count `n` and for width and height (prefixes `w_`, `h_`) the `SIZE_COLUMNS` statistics of
    `box_size_errors` rows."""
    rows = []
    groups = errors.groupby(list(by), sort=False) if by else [((), errors)]
    for key, group in groups:
        key = key if isinstance(key, tuple) else (key,)
        group = group[group["bin_nm"] != ""]
        for label in [b for b in bin_labels() if (group["bin_nm"] == b).any()] + ["all"]:
            part = group if label == "all" else group[group["bin_nm"] == label]
            row = dict(zip(by, key), bin_nm=label, n=len(part))
            for axis, size in (("w", "true_w_px"), ("h", "true_h_px")):
                stats = _stats(part[f"{axis}_err_px"].to_numpy(float), part[f"{axis}_rel"].to_numpy(float),
                               part[size].to_numpy(float))
                row.update({f"{axis}_{k}": v for k, v in stats.items()})
            rows.append(row)
    return pd.DataFrame(rows)


def size_bias_markdown(table: pd.DataFrame, by: Sequence[str] = ("time",)) -> str:
    """`size_bias_table` as a markdown table: per group and bin, n, the true median size, and for width and height
    the median / mean bias px, the MAD px and the median relative bias in per cent."""
    head = [*by, "bin", "n", "true w px", "w median / mean px", "w MAD px", "w median %",
            "true h px", "h median / mean px", "h MAD px", "h median %"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table.to_dict("records"):
        cells = [str(r[k]) for k in by]
        cells += ["all" if r["bin_nm"] == "all" else bin_title(r["bin_nm"]), str(int(r["n"]))]
        for axis in ("w", "h"):
            cells += [f"{r[f'{axis}_true_median_px']:.1f}",
                      f"{r[f'{axis}_bias_median_px']:+.2f} / {r[f'{axis}_bias_mean_px']:+.2f}",
                      f"{r[f'{axis}_mad_px']:.2f}", f"{100 * r[f'{axis}_rel_median']:+.1f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
