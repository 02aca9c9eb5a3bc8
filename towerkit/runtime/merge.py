"""Several detections CSVs (e.g. one per camera, from `towerkit detect` on each clip) replayed as one run.

Why: each camera's boxes are usually written to their own file, and merging them by hand is error-prone. The
files are merged by time, streamed: their frame-sets (`towerkit.runtime.replay`, each file in frame order) are
interleaved by `t_s`, and rows whose times fall in the same frame interval (`round(t_s * fps)`) form one frame-set
whose `frame` is that index. A camera may appear in one file only (two files with boxes of the same camera would
be two detectors' views of it, and which to believe is not this module's choice): a clash is a DataError naming
both files, at the clashing camera's first row.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

from towerkit.errors import DataError
from towerkit.runtime.replay import ReplayFrame

__all__ = ["merge_by_time"]


def merge_by_time(streams: Sequence[Iterable[ReplayFrame]], paths: Sequence[Path | str],
                  fps: float) -> Iterator[ReplayFrame]:
    """The frame-sets of every stream merged by time (see the module docstring); one stream passes unchanged."""
    if len(streams) == 1:
        yield from streams[0]
        return
    owner: dict[str, int] = {}

    def keyed(index: int, stream: Iterable[ReplayFrame]) -> Iterator[tuple[float, int, ReplayFrame]]:
        for item in stream:
            for camera_id in item.cameras:
                first = owner.setdefault(camera_id, index)
                if first != index:
                    raise DataError(f"camera {camera_id} has boxes in {paths[first]} and in {paths[index]}; each "
                                    "camera may appear in one detections file only")
            yield float(item.t_s), index, item

    pending: ReplayFrame | None = None
    for t_s, _, item in heapq.merge(*(keyed(i, s) for i, s in enumerate(streams)), key=lambda k: (k[0], k[1])):
        frame = int(round(t_s * fps))
        if pending is not None and frame == pending.frame:
            pending.cameras.update(item.cameras)
            continue
        if pending is not None:
            yield pending
        pending = ReplayFrame(frame, t_s, dict(item.cameras))
    if pending is not None:
        yield pending
