"""`time_utc` of an output row: absolute UTC time in ISO 8601, so positions can be joined with radar, ADS-B or logs.

Why two sources: a recorded file (video or detections CSV) knows only seconds since its start (`t_s`), so its
absolute time is the recording's start (`--start-time`) plus `t_s`; a live feed has no such start, and the time
a frame-set was complete (the wall clock when its frames were decoded) is the best absolute time there is.
Without either the column stays empty.
"""

from __future__ import annotations

import time
from datetime import datetime, timedelta, timezone

from towerkit.errors import DataError

__all__ = ["UtcClock", "format_utc", "parse_start_time"]


def format_utc(moment: datetime) -> str:
    """ISO 8601 in UTC, rounded to the millisecond, with a `Z` (e.g. 2026-12-16T20:10:00.067Z for 2/30 s)."""
    rounded = moment.astimezone(timezone.utc) + timedelta(microseconds=500)  # isoformat truncates: round half up
    return rounded.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def parse_start_time(text: str) -> datetime:
    """`--start-time`: ISO 8601 with a zone (`2026-12-16T08:30:00Z`, `...+08:00`); DataError otherwise."""
    try:
        moment = datetime.fromisoformat(text.strip().replace("Z", "+00:00").replace("z", "+00:00"))
    except ValueError:
        raise DataError(f"--start-time {text!r}: not an ISO 8601 time (e.g. 2026-12-16T08:30:00Z)") from None
    if moment.tzinfo is None:
        raise DataError(f"--start-time {text!r}: give the time zone (a trailing Z for UTC, or +08:00); "
                        "a recording's local time is ambiguous")
    return moment.astimezone(timezone.utc)


class UtcClock:
    """Stamps rows: `start_utc + t_s` when a start time is known, the wall clock when `wall_clock`, else None."""

    def __init__(self, start_utc: datetime | None = None, wall_clock: bool = False) -> None:
        if start_utc is not None and start_utc.tzinfo is None:
            raise ValueError("start_utc must be timezone-aware")
        self.start_utc = start_utc
        self.wall_clock = wall_clock and start_utc is None

    def stamp(self, t_s: float, ready_s: float | None = None) -> str | None:
        """The row's time: from `t_s`, or from the wall clock when the frame-set was complete (`ready_s`, a
        time.perf_counter() value; now when None)."""
        if self.start_utc is not None:
            return format_utc(self.start_utc + timedelta(seconds=float(t_s)))
        if self.wall_clock:
            ago_s = 0.0 if ready_s is None else max(time.perf_counter() - ready_s, 0.0)
            return format_utc(datetime.now(timezone.utc) - timedelta(seconds=ago_s))
        return None
