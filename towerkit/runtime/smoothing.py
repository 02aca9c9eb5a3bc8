"""`towerkit run --smooth-s S`: the sinks receive each row S seconds late, with the fixed-lag smoother's position.

Why a sink wrapper: the runtime's loop stays live (detection, the causal filter, the annotated video and the
`on_row` callback see each frame-set at once); only what is written waits for the S seconds of later frames the
smoother (towerkit.track.smoother, run by the TrackStage) needs. Each held row is written once its smoothed estimate
is released, with `smooth_lag_s` saying how many seconds of later frames it used; at the end of the stream (close,
or an interrupted run) the held rows are smoothed over what there is and written before the sinks finish, so an
interrupted run loses nothing it would have written live.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from pathlib import Path

from towerkit.runtime.outputs import PositionRow, Sink
from towerkit.track import TrackEstimate
from towerkit.runtime.rows import RowBuilder
from towerkit.runtime.tracking import TrackStage
from towerkit.runtime.volume import VolumeGate


class SmoothingSink:
    """Holds rows until the track stage releases their smoothed estimate, then writes them to `sinks`."""

    def __init__(self, sinks: Sequence[Sink], builder: RowBuilder, track: TrackStage, gate: VolumeGate) -> None:
        if track.smoother is None:
            raise ValueError("the track stage has no smoother (TrackStage(..., smooth_lag_s=S))")
        self.sinks = list(sinks)
        self.builder = builder
        self.track = track
        self.gate = gate
        self._held: deque[PositionRow] = deque()

    def write(self, row: PositionRow) -> None:
        self._held.append(row)
        self._drain()

    def _drain(self) -> None:
        released = self.track.released
        while released and self._held:
            estimate, lag_s = released[0]
            row = self._held[0]
            if estimate.t_s > row.t_s:  # a row the filter never saw (none in a normal run): written as it was
                self._forward(self._held.popleft())
                continue
            released.pop(0)
            if estimate.t_s < row.t_s:  # an estimate of a frame-set whose row was never written
                continue
            self._forward(self._smoothed(self._held.popleft(), estimate, lag_s))

    def _smoothed(self, live: PositionRow, estimate: TrackEstimate, lag_s: float) -> PositionRow:
        """The smoothed row; a row the live run showed no position for (lost, or withheld by the approach volume)
        stays as it was, and so does one whose smoothed position would leave the volume."""
        if not live.located:
            return live
        row = self.builder.smoothed_row(live, estimate, lag_s)
        if not row.located or row.along_m is None or row.cross_m is None:
            return live
        up = None if row.h_ell_m is None else row.h_ell_m - self.gate.threshold_h_ell_m
        return live if self.gate.volume.problem(row.along_m, row.cross_m, up) is not None else row

    def _forward(self, row: PositionRow) -> None:
        for sink in self.sinks:
            sink.write(row)

    def _finish_held(self) -> None:
        self.track.finish()
        self._drain()
        while self._held:
            self._forward(self._held.popleft())

    def close(self) -> None:
        self._finish_held()
        for sink in self.sinks:
            sink.close()

    def abort(self) -> None:
        for sink in self.sinks:
            abort = getattr(sink, "abort", None)
            if abort is not None:
                abort()

    def interrupt(self) -> Path | None:
        paths = self.interrupt_paths()
        return paths[0] if paths else None

    def interrupt_paths(self) -> list[Path]:
        """Every held row written (smoothed over what there is), then each sink's partial file."""
        self._finish_held()
        paths = [getattr(sink, "interrupt", lambda: None)() for sink in self.sinks]
        return [p for p in paths if p is not None]
