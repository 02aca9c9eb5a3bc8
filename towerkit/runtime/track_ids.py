"""`track_id`: one number per track the filter runs, so successive arrivals in one run can be told apart.

A new id starts whenever the track filter starts a new track: its first estimate ("init": the first arrival, one
after the previous track was dropped for a gap longer than `max_coast_s`, or after time went backwards) or a
rebuilt track ("restart", where the filter supports it). Frames without a track ("lost") have no id.
"""

from __future__ import annotations

__all__ = ["NEW_TRACK_STATUSES", "TrackNumbers"]

#: Track filter statuses that begin a new track.
NEW_TRACK_STATUSES = frozenset({"init", "restart"})


class TrackNumbers:
    """Numbers the tracks of one run 1, 2, 3, ... from the filter's per-frame status."""

    def __init__(self) -> None:
        self._last = 0
        self._current: int | None = None

    def number(self, status: str) -> int | None:
        """The track id of a frame with this filter status (None when there is no track)."""
        if status in NEW_TRACK_STATUSES:
            self._last += 1
            self._current = self._last
        elif status == "lost":
            self._current = None
        return self._current
