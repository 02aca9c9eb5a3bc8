"""One frame-set's chosen boxes -> its output row: positioner, track filter, then the frame-set's one WGS84 conversion.

Positions stay in runway-frame metres from the positioner through the track filter; the row's latitude, longitude
and heights (the shown position's and, with the track filter, the raw per-frame estimate's) come from a single
`RunwayFrame.runway_to_geodetic` call per frame-set, made here, just before the row goes to the sinks.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from towerkit.bundle.load import Bundle
from towerkit.positioning import RunwayPosition
from towerkit.runtime.outputs import PositionRow
from towerkit.runtime.timing import StageTimes
from towerkit.runtime.box_ekf_stage import BoxEkfStage
from towerkit.runtime.tracking import TrackStage
from towerkit.track import TrackEstimate
from towerkit.track.derived import DerivedQuantities

Geodetic = tuple[float, float, float]


class RowBuilder:
    """The bundle's ONNX positioner and (when on) the track stage, turning each frame-set into a PositionRow."""

    def __init__(self, bundle: Bundle, threads: int = 1, track: "TrackStage | BoxEkfStage | None" = None,
                 aircraft_type: str | None = None) -> None:
        self.positioner = bundle.positioner(threads)
        #: the type input (None without a type): ModelMismatchError here, before the first frame, if it cannot be used
        self.size_scale = None if aircraft_type is None else self.positioner.size_scale(aircraft_type)
        self.runway_frame = bundle.runway_frame()
        self.with_height = bundle.manifest.output.with_height
        self.geoid_m = bundle.airport.geoid_undulation_m
        self.track = track
        self.derived = DerivedQuantities(self.runway_frame, 3 if self.with_height else 2)

    def build(self, frame_index: int, t_s: float, boxes: Mapping[str, np.ndarray], ready_s: float,
              times: StageTimes) -> PositionRow:
        """Row of one frame-set from its chosen boxes (camera id -> (x, y, w, h)); latency_ms counts from `ready_s`
        (the frame-set complete) to the row being ready, filter and conversion included."""
        started = time.perf_counter()
        slots, detected = self.positioner.slot_boxes(boxes)
        position = self.positioner.predict_batch(slots, detected, size_scale=self.size_scale)[0]
        estimated = time.perf_counter()
        if boxes:
            times.add("estimate", estimated - started)
        tracked = None
        if self.track is not None:
            if isinstance(self.track, BoxEkfStage):  # it measures the boxes as the model read them
                measured = self.positioner.measured_boxes(slots, detected, self.size_scale)
                tracked = self.track.apply(frame_index, t_s, position, measured[0], detected[0])
            else:
                tracked = self.track.apply(frame_index, t_s, position)
            times.add("track", time.perf_counter() - estimated)
        converting = time.perf_counter()
        row = self.row(frame_index, t_s, position, tracked)
        done = time.perf_counter()
        if row.located or row.raw_lat_deg is not None:
            times.add("geodesy", done - converting)
        return replace(row, latency_ms=(done - ready_s) * 1000.0)

    def row(self, frame_index: int, t_s: float, raw: RunwayPosition, tracked: TrackEstimate | None) -> PositionRow:
        """The row of the position shown (the track's with the filter on, else the raw estimate) and the raw one."""
        raw_m = raw.runway_m if raw.located else None
        shown_m = raw_m if tracked is None else (tracked.position_m if tracked.has_position else None)
        kept_m = raw_m if tracked is not None else None
        shown, kept = self.geodetic([shown_m, kept_m])
        fields: dict[str, Any] = {}
        if shown_m is not None and shown is not None:
            along = float(shown_m[0])
            fields.update(lat_deg=shown[0], lon_deg=shown[1], along_m=along, cross_m=float(shown_m[1]),
                          dtt_nm=float(self.runway_frame.distance_to_touchdown_nm(along)))
            if self.with_height:
                fields.update(h_ell_m=shown[2], h_msl_m=shown[2] - self.geoid_m)
        if tracked is not None:
            fields.update(self.tracked_fields(tracked))
            fields["track"] = tracked.status
            fields["provisional"] = tracked.provisional if tracked.has_position else None
            fields["track_id"] = self.track.track_id if self.track is not None else None
            if kept is not None:
                fields.update(raw_lat_deg=kept[0], raw_lon_deg=kept[1], raw_h_ell_m=kept[2] if self.with_height else None)
        empty = dict.fromkeys(("lat_deg", "lon_deg", "h_ell_m", "h_msl_m", "along_m", "cross_m", "dtt_nm"))
        return PositionRow(frame=frame_index, t_s=t_s, cameras=raw.cameras_used, latency_ms=0.0, **{**empty, **fields})

    def tracked_fields(self, tracked: TrackEstimate, lag_s: float = 0.0) -> dict[str, Any]:
        """The track's sigmas, derived quantities (towerkit.track.derived) and smoothing lag, as row fields."""
        fields: dict[str, Any] = {"smooth_lag_s": lag_s}
        if not tracked.has_position or tracked.covariance is None:
            return fields
        d = self.derived.dims
        state = np.concatenate([tracked.position_m, tracked.velocity_mps])
        q = self.derived.of(state, tracked.covariance[: 2 * d, : 2 * d])
        fields.update(along_sigma_m=float(tracked.sigma_m[0]), cross_sigma_m=q.cross_track_sigma_m, gs_kt=q.ground_speed_kt,
                      gs_sigma_kt=q.ground_speed_sigma_kt, tt_threshold_s=q.time_to_threshold_s,
                      tt_threshold_sigma_s=q.time_to_threshold_sigma_s)
        if self.with_height:
            fields.update(vs_fpm=q.vertical_speed_fpm, vs_sigma_fpm=q.vertical_speed_sigma_fpm,
                          gp_dev_ft=q.glide_path_deviation_ft, gp_dev_sigma_ft=q.glide_path_deviation_sigma_ft,
                          gp_dev_dots=q.glide_path_deviation_dots, gp_dev_sigma_dots=q.glide_path_deviation_sigma_dots)
        return fields

    def smoothed_row(self, live: PositionRow, smoothed: TrackEstimate, lag_s: float) -> PositionRow:
        """`live` (a written-later row) with the smoothed track's position and derived fields in place of the live
        filter's; the raw estimate, cameras, status and times stay."""
        cleared = dict.fromkeys(("lat_deg", "lon_deg", "h_ell_m", "h_msl_m", "along_m", "cross_m", "dtt_nm",
                                 "along_sigma_m", "cross_sigma_m", "gs_kt", "gs_sigma_kt", "tt_threshold_s",
                                 "tt_threshold_sigma_s", "vs_fpm", "vs_sigma_fpm", "gp_dev_ft", "gp_dev_sigma_ft",
                                 "gp_dev_dots", "gp_dev_sigma_dots"))
        fields: dict[str, Any] = {**cleared, **self.tracked_fields(smoothed, lag_s)}
        if smoothed.has_position:
            (shown,) = self.geodetic([smoothed.position_m])
            assert shown is not None
            along = float(smoothed.position_m[0])
            fields.update(lat_deg=shown[0], lon_deg=shown[1], along_m=along, cross_m=float(smoothed.position_m[1]),
                          dtt_nm=float(self.runway_frame.distance_to_touchdown_nm(along)))
            if self.with_height:
                fields.update(h_ell_m=shown[2], h_msl_m=shown[2] - self.geoid_m)
        return replace(live, **fields)

    def geodetic(self, positions: Sequence[np.ndarray | None]) -> list[Geodetic | None]:
        """(lat_deg, lon_deg, h_ell_m) of each runway position (D,) given (None stays None), in one conversion.
        A position without up (a 2-D model) is converted at the threshold height: lat/lon do not depend on it."""
        given = [p for p in positions if p is not None]
        if not given:
            return [None] * len(positions)
        along = np.array([p[0] for p in given], dtype=np.float64)
        cross = np.array([p[1] for p in given], dtype=np.float64)
        up = np.array([p[2] if len(p) > 2 else 0.0 for p in given], dtype=np.float64)
        lat, lon, h_ell = self.runway_frame.runway_to_geodetic(along, cross, up)
        values = iter(zip(np.asarray(lat).tolist(), np.asarray(lon).tolist(), np.asarray(h_ell).tolist()))
        return [None if p is None else next(values) for p in positions]
