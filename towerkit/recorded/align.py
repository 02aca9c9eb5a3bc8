"""Time alignment of a recording: camera rows -> frame-sets, surveillance -> the truth at each frame-set's time.

Frame-sets: the detection rows sorted by time; a row within `frame_tolerance_s` of the first row of the open
frame-set joins it, any later row opens the next one. A frame-set's time is the mean of its rows' times. A camera
twice in one frame-set is an error (two boxes for one frame, or a tolerance wider than half a frame interval).

Truth: surveillance positions are taken to the runway frame (pyproj, docs/CONVENTIONS.md section 3) and interpolated
linearly there, between the two samples around the frame-set's time, never in latitude/longitude degrees. A
frame-set before the first or after the last sample of an approach, or between two samples more than
`max_truth_gap_s` apart (unless it is at a sample's exact time), gets no truth: it is dropped and counted
(`Drops`), never extrapolated. Linear
interpolation between samples dt apart is off by at most a_max * dt^2 / 8 (a_max: the aircraft's acceleration;
0.57 m for a 25 deg bank turn and dt = 1 s, centimetres on a straight decelerating final).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timedelta, timezone

import numpy as np

from towerkit.descriptors import Airport
from towerkit.errors import DataError
from towerkit.geo import RunwayFrame
from towerkit.recorded.altitude import (
    STANDARD_PRESSURE_HPA,
    geometric_to_ellipsoidal_m,
    pressure_altitude_to_msl_m,
)
from towerkit.recorded.format import DETECTIONS_FILE, Recording

Notify = Callable[[str], None]


@dataclass(frozen=True)
class FrameSetRows:
    """F frame-sets over the recording's camera slots: t_utc_s (F,), boxes_px (F, N, 4) NaN where not detected,
    detected (F, N)."""

    camera_ids: tuple[str, ...]
    t_utc_s: np.ndarray
    boxes_px: np.ndarray
    detected: np.ndarray


def group_frame_sets(recording: Recording) -> FrameSetRows:
    """The detection rows grouped into frame-sets (module docstring)."""
    rows = recording.detections.sort_values("t_utc_s", kind="stable")
    cameras = recording.camera_ids
    t = rows["t_utc_s"].to_numpy(np.float64)
    tolerance = recording.meta.frame_tolerance_s
    group = np.zeros(len(t), dtype=np.int64)
    start, current = (t[0] if len(t) else 0.0), 0
    for i in range(1, len(t)):  # greedy: a group is anchored at its first row, so it never drifts
        if t[i] - start > tolerance:
            current, start = current + 1, t[i]
        group[i] = current
    n_sets = int(group[-1]) + 1 if len(t) else 0
    slot = np.array([cameras.index(c) for c in rows["camera_id"]], dtype=np.int64)
    boxes = np.full((n_sets, len(cameras), 4), np.nan)
    detected = np.zeros((n_sets, len(cameras)), dtype=bool)
    lines = rows["line"].to_numpy()
    owner = np.full((n_sets, len(cameras)), -1, dtype=np.int64)
    xywh = rows[["x_px", "y_px", "w_px", "h_px"]].to_numpy(np.float64)
    for i in range(len(t)):
        g, s = group[i], slot[i]
        if detected[g, s]:
            raise DataError(
                f"{recording.root / DETECTIONS_FILE}: row {lines[i]}: camera {cameras[s]} already has a box in this "
                f"frame-set (row {owner[g, s]}, within frame_tolerance_s = {tolerance:g} s); one box per camera and "
                "frame, and a tolerance below half a frame interval")
        detected[g, s], boxes[g, s], owner[g, s] = True, xywh[i], lines[i]
    sums = np.bincount(group, weights=t, minlength=n_sets) if n_sets else np.zeros(0)
    counts = np.bincount(group, minlength=n_sets) if n_sets else np.zeros(0)
    return FrameSetRows(cameras, sums / np.maximum(counts, 1), boxes, detected)


def ellipsoidal_heights_m(recording: Recording, airport: Airport, notify: Notify) -> np.ndarray:
    """(R,) ellipsoidal height of every surveillance row: geometric altitude where given (recording.yaml
    `geometric_reference`), else pressure altitude with the QNH through the ISA (towerkit.recorded.altitude), then
    + the airport's geoid undulation. Warns once when barometric altitude is used without a QNH."""
    meta, table = recording.meta, recording.surveillance
    geom = table["alt_geom_ft"].to_numpy(np.float64)
    baro = table["alt_baro_ft"].to_numpy(np.float64)
    use_geom = np.isfinite(geom)
    h = np.full(len(table), np.nan)
    h[use_geom] = geometric_to_ellipsoidal_m(geom[use_geom], meta.geometric_reference, airport.geoid_undulation_m)
    if (~use_geom).any():
        qnh = meta.qnh_hpa
        if qnh is None:
            notify(f"{recording.root / 'recording.yaml'}: no qnh_hpa; barometric altitudes are read at the standard "
                   f"{STANDARD_PRESSURE_HPA:g} hPa (each hPa of QNH off is about 8 m of height): give the session's QNH")
            qnh = STANDARD_PRESSURE_HPA
        h[~use_geom] = pressure_altitude_to_msl_m(baro[~use_geom], qnh) + airport.geoid_undulation_m
    return h


def approach_index(recording: Recording) -> np.ndarray:
    """(R,) approach number of each surveillance row: a new approach after a silence longer than approach_gap_s or
    when callsign or icao24 changes."""
    table = recording.surveillance
    gap = np.diff(table["t_utc_s"].to_numpy(np.float64)) > recording.meta.approach_gap_s
    for column in ("callsign", "icao24"):
        values = table[column].to_numpy(object)
        gap |= values[1:] != values[:-1]
    return np.concatenate([[0], np.cumsum(gap)]).astype(np.int64)


def approach_names(recording: Recording, index: np.ndarray) -> list[str]:
    """A name per approach: its callsign, else its icao24, else a01, a02, ...; a name used twice gets '#2', ..."""
    table, names, seen = recording.surveillance, [], {}
    for k in range(int(index.max()) + 1):
        first = int(np.flatnonzero(index == k)[0])
        name = str(table["callsign"].iloc[first]) or str(table["icao24"].iloc[first]) or f"a{k + 1:02d}"
        seen[name] = seen.get(name, 0) + 1
        names.append(name if seen[name] == 1 else f"{name}#{seen[name]}")
    return names


@dataclass(frozen=True)
class Drops:
    """Frame-sets that got no truth, by reason: outside every approach's surveillance (before its first sample,
    after its last, between two approaches) or inside one approach but in a gap over max_truth_gap_s."""

    outside: int = 0
    in_gap: int = 0

    @property
    def total(self) -> int:
        return self.outside + self.in_gap

    def describe(self, max_gap_s: float) -> str:
        return (f"{self.total} frame-set(s) without truth dropped (never extrapolated): {self.outside} outside an "
                f"approach's surveillance samples, {self.in_gap} in a surveillance gap over {max_gap_s:g} s")


@dataclass(frozen=True)
class AlignedRecording:
    """S frame-sets with truth, in time order. Per frame-set: approach (name), frame (module `RecordingMeta.fps`),
    t_utc_s, t_s (since the approach's first surveillance sample), time_of_day ('HH:MM' local of the approach's
    start), lat_deg, lon_deg, h_ell_m, runway_m (S, 3), dtt_nm, track_deg / pitch_deg (of the interpolated
    velocity; pitch = flight path angle) and bank_deg (0: surveillance gives no bank), boxes_px (S, N, 4) and
    detected (S, N). `aircraft_types`: approach name -> type code or ''."""

    camera_ids: tuple[str, ...]
    approach: np.ndarray
    frame: np.ndarray
    t_utc_s: np.ndarray
    t_s: np.ndarray
    time_of_day: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    h_ell_m: np.ndarray
    runway_m: np.ndarray
    dtt_nm: np.ndarray
    track_deg: np.ndarray
    pitch_deg: np.ndarray
    bank_deg: np.ndarray
    boxes_px: np.ndarray
    detected: np.ndarray
    n_frame_sets: int
    drops: Drops
    aircraft_types: dict[str, str]

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


def _local_hhmm(epoch_s: float, offset_hours: float) -> str:
    moment = datetime.fromtimestamp(epoch_s, tz=timezone.utc) + timedelta(hours=offset_hours)
    return moment.strftime("%H:%M")


def align_recording(recording: Recording, frame: RunwayFrame, notify: Notify = print) -> AlignedRecording:
    """Frame-sets of the recording with the truth interpolated to their times (module docstring); `notify` gets the
    QNH warning and one line counting the dropped frame-sets when there are any."""
    meta, table = recording.meta, recording.surveillance
    sets = group_frame_sets(recording)
    ts = table["t_utc_s"].to_numpy(np.float64)
    h_ell = ellipsoidal_heights_m(recording, frame.airport, notify)
    along, cross, up = frame.geodetic_to_runway(table["lat_deg"].to_numpy(), table["lon_deg"].to_numpy(), h_ell)
    points = np.stack([along, cross, up], axis=1)
    approach = approach_index(recording)
    names = approach_names(recording, approach)
    t = sets.t_utc_s
    j = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2)
    same = approach[j] == approach[j + 1]
    inside = (t >= ts[j]) & (t <= ts[j + 1])
    dt = ts[j + 1] - ts[j]
    segment = same & (dt <= meta.max_truth_gap_s)  # an interval truth may be interpolated over
    exact = (t == ts[j]) | (t == ts[j + 1])  # a frame-set at a sample's own time takes that sample
    ok = (inside & segment) | exact
    drops = Drops(outside=int((~ok & ~(inside & same)).sum()), in_gap=int((~ok & inside & same).sum()))
    if drops.total:
        notify(drops.describe(meta.max_truth_gap_s))
    j, t, segment = j[ok], t[ok], segment[ok]
    w = np.where(segment, (t - ts[j]) / np.where(segment, dt[ok], 1.0), np.where(t == ts[j], 0.0, 1.0))[:, None]
    runway = (1.0 - w) * points[j] + w * points[j + 1]
    # Velocity of the interval used; a sample on its own (its interval refused) takes its neighbour interval's.
    used = np.where(segment, j, np.clip(np.where(t == ts[j], j - 1, j + 1), 0, len(ts) - 2))
    velocity = (points[used + 1] - points[used]) / (ts[used + 1] - ts[used])[:, None]
    j = np.where(t == ts[j + 1], j + 1, j)  # the sample's approach, for a frame-set on an approach's last sample
    ground_speed = np.hypot(velocity[:, 0], velocity[:, 1])
    track = (frame.runway.course_deg + np.degrees(np.arctan2(velocity[:, 1], velocity[:, 0]))) % 360.0
    lat, lon, h = frame.runway_to_geodetic(runway[:, 0], runway[:, 1], runway[:, 2])
    first_sample = {k: ts[np.flatnonzero(approach == k)[0]] for k in np.unique(approach[j])}
    start = np.array([first_sample[k] for k in approach[j]], dtype=np.float64)
    t_s = t - start
    if meta.fps is not None:
        frame_index = np.rint(t_s * meta.fps).astype(np.int64)
    else:
        frame_index = np.zeros(len(t), dtype=np.int64)
        for k in np.unique(approach[j]):
            rows = approach[j] == k
            frame_index[rows] = np.arange(int(rows.sum()))
    types = {}
    for k, name in enumerate(names):
        listed = [x for x in table["aircraft_type"].to_numpy(object)[approach == k] if x]
        types[name] = listed[0] if listed else (meta.aircraft_type or "")
    return AlignedRecording(
        camera_ids=sets.camera_ids,
        approach=np.array([names[k] for k in approach[j]], dtype=str),
        frame=frame_index, t_utc_s=t, t_s=t_s,
        time_of_day=np.array([_local_hhmm(s, meta.utc_offset_hours) for s in start], dtype=str),
        lat_deg=np.asarray(lat), lon_deg=np.asarray(lon), h_ell_m=np.asarray(h), runway_m=runway,
        dtt_nm=np.asarray(frame.distance_to_touchdown_nm(runway[:, 0])), track_deg=track,
        pitch_deg=np.degrees(np.arctan2(velocity[:, 2], np.maximum(ground_speed, 1e-9))),
        bank_deg=np.zeros(len(t)), boxes_px=sets.boxes_px[ok], detected=sets.detected[ok],
        n_frame_sets=len(sets.t_utc_s), drops=drops, aircraft_types=types,
    )


def align_with_truth(recording: Recording, frame: RunwayFrame, notify: Notify = print) -> AlignedRecording:
    """`align_recording`, refusing (DataError naming the recording) a recording where no frame-set has truth."""
    aligned = align_recording(recording, frame, notify)
    if not len(aligned):
        raise DataError(f"{recording.root}: no frame-set has truth ({aligned.drops.describe(recording.meta.max_truth_gap_s)})")
    return aligned
