"""The EvalSet of a recording (towerkit.recorded): its aligned frame-sets, scored exactly like the simulator's test
frames.

A recording has no true boxes (nothing projected the truth into the cameras), so `true_boxes_px` is NaN and
`visible` is `detected`: the Cramer-Rao bound and the noise x2 re-draw, which need true boxes, cannot run on it.
Attitude comes from the interpolated truth (track and flight path angle of the surveillance velocity, wings level).
"""

from __future__ import annotations

import numpy as np

from towerkit.evaluate.samples import EvalSet
from towerkit.recorded import AlignedRecording


def eval_set_of_recording(aligned: AlignedRecording) -> EvalSet:
    """Every aligned frame-set (each has at least one box: frames without one have no detection row)."""
    return EvalSet(
        camera_ids=aligned.camera_ids, scenario_id=aligned.approach, frame=aligned.frame,
        time_of_day=aligned.time_of_day, lat_deg=aligned.lat_deg, lon_deg=aligned.lon_deg, h_ell_m=aligned.h_ell_m,
        runway_m=aligned.runway_m, dtt_nm=aligned.dtt_nm, track_deg=aligned.track_deg, pitch_deg=aligned.pitch_deg,
        bank_deg=aligned.bank_deg, true_boxes_px=np.full(aligned.boxes_px.shape, np.nan),
        visible=aligned.detected.copy(), boxes_px=aligned.boxes_px, detected=aligned.detected, t_s=aligned.t_s,
    )
