"""Recorded data (docs/DATASET.md "Recorded data"): a real session's camera boxes and ADS-B / multilateration
truth, read and validated (format.py, times.py), aligned in time with the truth interpolated in the runway frame
(align.py), pressure altitude turned into ellipsoidal height (altitude.py), and a simulated dataset written in the
same format (write.py). Tower side: numpy, pandas, pyproj, pydantic; no torch (evaluating needs a model:
towerkit.workflows.evaluate_recorded)."""

from towerkit.recorded.align import AlignedRecording, Drops, align_recording, align_with_truth, group_frame_sets
from towerkit.recorded.altitude import msl_to_pressure_altitude_ft, pressure_altitude_to_msl_m
from towerkit.recorded.format import Recording, RecordingMeta, load_recording
from towerkit.recorded.write import RecordingWriteConfig, write_recording

__all__ = [
    "AlignedRecording", "Drops", "Recording", "RecordingMeta", "RecordingWriteConfig", "align_recording", "align_with_truth",
    "group_frame_sets", "load_recording", "msl_to_pressure_altitude_ft", "pressure_altitude_to_msl_m",
    "write_recording",
]
