"""Fixed-format CSV text for the dataset's tables, so the same inputs give byte-identical files.

A column is written with one format for all its rows: text as is, integers in decimal, floats with a fixed number of
decimals (`%.{d}f`), NaN as an empty field. Writing the text to disk is towerkit.files' job (atomic).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

ColumnFormat = str | int  # "str", "int", or the number of decimals of a float column


def format_column(values: np.ndarray | Sequence[object], fmt: ColumnFormat) -> list[str]:
    """One column as strings (see the module docstring)."""
    if fmt == "str":
        return [str(v) for v in values]
    array = np.asarray(values)
    if fmt == "int":
        return [str(v) for v in array.astype(np.int64).tolist()]
    spec = f"{{:.{int(fmt)}f}}"
    floats = np.asarray(array, dtype=np.float64)
    return ["" if v != v else spec.format(v + 0.0) for v in floats.tolist()]


def quantise_values(values: np.ndarray, decimals: int) -> np.ndarray:
    """Round to `decimals` as a float column is written: rint(x * 10^d) / 10^d is the double nearest to a d-decimal
    number (one correctly rounded division), so `%.{d}f` writes exactly that number and reading it back gives it."""
    scale = 10.0**decimals
    return np.rint(np.asarray(values, dtype=np.float64) * scale) / scale


def csv_text(columns: Mapping[str, tuple[np.ndarray | Sequence[object], ColumnFormat]]) -> str:
    """CSV text (header + rows, '\\n' line ends, trailing newline) from name -> (values, format), all equal length."""
    names = list(columns)
    lengths = {len(values) for values, _ in columns.values()}
    if len(lengths) > 1:
        raise ValueError(f"columns differ in length: { {n: len(columns[n][0]) for n in names} }")
    formatted = [format_column(values, fmt) for values, fmt in columns.values()]
    lines = [",".join(names)]
    lines.extend(",".join(row) for row in zip(*formatted))
    return "\n".join(lines) + "\n"
