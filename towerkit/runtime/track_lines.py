"""One GeoJSON LineString per track (RFC 7946), next to the per-frame Points: the arrival as one geometry.

The line of a track is its filtered positions in frame order; it is written when the track ends (the next row
belongs to another track or to none) or when the output closes, so a partial file holds the lines of finished
tracks. A track with a single position has no line (a LineString needs two). Properties: `track_id`, first and
last `frame`, `t_s` and `time_utc`, and `n_points`.
"""

from __future__ import annotations

from typing import Any

__all__ = ["TrackLines"]


class TrackLines:
    """Collects rows' coordinates per track id and hands back finished LineString features."""

    def __init__(self) -> None:
        self._track_id: int | None = None
        self._coordinates: list[list[float]] = []
        self._first: dict[str, Any] = {}
        self._last: dict[str, Any] = {}

    def add(self, values: dict[str, Any], coordinates: list[float] | None) -> list[dict[str, Any]]:
        """One row's values (row_values) and Point coordinates (None without a position) -> finished lines."""
        track_id = values.get("track_id")
        finished = self.finish() if track_id != self._track_id else []
        if track_id is None or coordinates is None:
            return finished
        if track_id != self._track_id:
            self._track_id, self._first = track_id, values
        self._coordinates.append(coordinates)
        self._last = values
        return finished

    def finish(self) -> list[dict[str, Any]]:
        """The current track's line (if it has two points or more); starts over."""
        coordinates, track_id, first, last = self._coordinates, self._track_id, self._first, self._last
        self._coordinates, self._track_id, self._first, self._last = [], None, {}, {}
        if track_id is None or len(coordinates) < 2:
            return []
        properties = {"track_id": track_id, "first_frame": first.get("frame"), "last_frame": last.get("frame"),
                      "first_t_s": first.get("t_s"), "last_t_s": last.get("t_s"),
                      "first_time_utc": first.get("time_utc"), "last_time_utc": last.get("time_utc"),
                      "n_points": len(coordinates)}
        return [{"type": "Feature", "geometry": {"type": "LineString", "coordinates": coordinates},
                 "properties": properties}]
