"""The detections CSV read as a stream of frame-sets, with every limit checked before a value is used.

Why streaming: a day of boxes is millions of rows; loading it whole took minutes before the first position and
memory grew with the file. Rows are read line by line (each line capped at `max_line_bytes`, so one huge cell
cannot fill memory) and handed on frame by frame; at most `reorder_window_frames` frames are held back to put
slightly out-of-order rows in order (with one warning). Why limits: one stray row must not make an endless or
huge run: a frame beyond `max_frame` (before any int cast), a gap longer than `max_gap_s` between frames that
have rows, time going backwards for a camera, an empty camera id, a box of non-positive size or a non-finite
number are each one DataError naming the file, row and column.

Detections CSV (docs/RUNTIME.md), one row per box; frames without a box have no row:
    frame, t_s, camera_id, x_px, y_px, w_px, h_px, score[, class_id]
"""

from __future__ import annotations

import csv
import heapq
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.errors import DataError, preview

DETECTIONS_COLUMNS = ("frame", "t_s", "camera_id", "x_px", "y_px", "w_px", "h_px", "score")
_NUMBERS = ("t_s", "x_px", "y_px", "w_px", "h_px", "score")


class ReplayLimits(BaseModel):
    """What a detections CSV may hold (defaults: far above any real file, far below what hurts)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    max_line_bytes: Annotated[int, Field(ge=64, le=1 << 20)] = 4096
    #: 10^9 frames = a year of 30 fps video; larger is a corrupt cell, not a recording.
    max_frame: Annotated[int, Field(ge=1, le=1 << 62)] = 10**9
    max_abs_t_s: Annotated[float, Field(gt=0)] = 1e9
    #: The longest stretch without any row (each frame of it becomes an empty output row).
    max_gap_s: Annotated[float, Field(gt=0)] = 60.0
    reorder_window_frames: Annotated[int, Field(ge=0, le=100_000)] = 300


@dataclass(frozen=True)
class ReplayFrame:
    """One frame-set of the CSV: frame, t_s, camera_id -> (boxes (k, 4) float64, scores (k,) float32)."""

    frame: int
    t_s: float
    cameras: dict[str, tuple[np.ndarray, np.ndarray]]


@dataclass
class _Pending:
    t_s: float
    row: int
    boxes: dict[str, list[tuple[float, float, float, float, float]]] = field(default_factory=dict)


class DetectionReplay:
    """Iterate a detections CSV as `ReplayFrame`s in frame order (see the module docstring for the checks)."""

    def __init__(self, path: Path | str, fps: float, limits: ReplayLimits = ReplayLimits(),
                 notify: Callable[[str], None] = print) -> None:
        self.path = Path(path)
        self.fps = float(fps)
        self.limits = limits
        self.notify = notify
        if not self.path.is_file():
            raise DataError(f"detections file {self.path} does not exist; pass the CSV written by `towerkit detect`")
        self._handle = open(self.path, encoding="utf-8", errors="strict", newline="")
        try:
            header = self._line(1)
        except BaseException:
            self._handle.close()
            raise
        names = [h.strip() for h in next(csv.reader([header]), [])]
        missing = [c for c in DETECTIONS_COLUMNS if c not in names]
        if missing:
            self._handle.close()
            raise DataError(f"{self.path}: detections CSV lacks column(s) {', '.join(missing)}; "
                            f"expected columns {', '.join(DETECTIONS_COLUMNS)}")
        self._index = {c: names.index(c) for c in DETECTIONS_COLUMNS}
        self._width = len(names)
        self.rows = 0
        self.reordered = 0

    def _line(self, number: int) -> str:
        try:
            line = self._handle.readline(self.limits.max_line_bytes + 1)
        except UnicodeDecodeError:
            raise DataError(f"{self.path}: row {number}: not UTF-8 text") from None
        if len(line) > self.limits.max_line_bytes:
            raise DataError(f"{self.path}: row {number}: line longer than {self.limits.max_line_bytes} characters")
        return line

    def _number(self, cells: list[str], column: str, row: int) -> float:
        text = cells[self._index[column]].strip()
        try:
            value = float(text)
        except ValueError:
            raise DataError(f"{self.path}: row {row}: {column} is {preview(text)}, not a number") from None
        if not math.isfinite(value):
            raise DataError(f"{self.path}: row {row}: {column} is {preview(text)}, not a finite number")
        return value

    def _frame(self, cells: list[str], row: int) -> int:
        value = self._number(cells, "frame", row)
        if value < 0 or value != math.floor(value):
            raise DataError(f"{self.path}: row {row}: frame is {value:g}; frames are non-negative integers")
        if value > self.limits.max_frame:
            raise DataError(f"{self.path}: row {row}: frame {value:g} is beyond the limit {self.limits.max_frame:g} "
                            "(a corrupt cell?)")
        return int(value)

    def _rows(self) -> Iterator[tuple[int, int, float, str, tuple[float, float, float, float, float]]]:
        """(row number, frame, t_s, camera_id, (x, y, w, h, score)) per data line, checked."""
        number = 1
        while True:
            number += 1
            line = self._line(number)
            if not line:
                return
            if not line.strip():
                continue
            cells = next(csv.reader([line]))
            if len(cells) != self._width:
                raise DataError(f"{self.path}: row {number}: {len(cells)} cells, the header has {self._width}")
            frame = self._frame(cells, number)
            x, y, w, h, score = (self._number(cells, c, number) for c in _NUMBERS[1:])
            t_s = self._number(cells, "t_s", number)
            if abs(t_s) > self.limits.max_abs_t_s:
                raise DataError(f"{self.path}: row {number}: t_s {t_s:g} is beyond +-{self.limits.max_abs_t_s:g} s")
            if w <= 0 or h <= 0:
                raise DataError(f"{self.path}: row {number}: w_px and h_px must be > 0 (got {w:g}, {h:g})")
            camera_id = cells[self._index["camera_id"]].strip()
            if not camera_id:
                raise DataError(f"{self.path}: row {number}: camera_id is empty")
            self.rows += 1
            yield number, frame, t_s, camera_id, (x, y, w, h, score)

    def __iter__(self) -> Iterator[ReplayFrame]:
        limits = self.limits
        pending: dict[int, _Pending] = {}
        order: list[int] = []
        emitted: int | None = None
        last_t: dict[str, float] = {}
        max_gap = max(1, int(math.ceil(limits.max_gap_s * self.fps)))
        newest = -1

        def release(upto: int) -> Iterator[ReplayFrame]:
            nonlocal emitted
            while order and order[0] <= upto:
                frame = heapq.heappop(order)
                item = pending.pop(frame)
                for camera_id in item.boxes:
                    if camera_id in last_t and item.t_s <= last_t[camera_id]:
                        raise DataError(f"{self.path}: row {item.row}: t_s {item.t_s:g} of camera {camera_id} is not "
                                        f"after its previous frame's {last_t[camera_id]:g}; time must increase")
                    last_t[camera_id] = item.t_s
                emitted = frame
                cameras = {c: (np.array([b[:4] for b in v], np.float64), np.array([b[4] for b in v], np.float32))
                           for c, v in sorted(item.boxes.items())}
                yield ReplayFrame(frame, item.t_s, cameras)

        try:
            for number, frame, t_s, camera_id, box in self._rows():
                if emitted is not None and frame <= emitted:
                    raise DataError(f"{self.path}: row {number}: frame {frame} comes after frame {emitted} was "
                                    f"replayed; rows more than {limits.reorder_window_frames} frames out of order")
                if newest >= 0 and frame - newest > max_gap:  # checked on reading: no row of the run is written
                    raise DataError(f"{self.path}: row {number}: frame {frame} follows frame {newest}: a gap of "
                                    f"{(frame - newest) / self.fps:g} s without rows (limit {limits.max_gap_s:g} s)")
                if frame < newest and not self.reordered:
                    self.notify(f"{self.path}: row {number}: frame {frame} after frame {newest}; rows are put back "
                                "in frame order")
                self.reordered += frame < newest
                newest = max(newest, frame)
                item = pending.get(frame)
                if item is None:
                    item = pending[frame] = _Pending(t_s, number)
                    heapq.heappush(order, frame)
                item.boxes.setdefault(camera_id, []).append(box)
                yield from release(newest - limits.reorder_window_frames)
            yield from release(newest)
        finally:
            self._handle.close()
