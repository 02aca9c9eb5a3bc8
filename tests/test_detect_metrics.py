"""Detection scoring (detect-eval) and the detection / truth CSV files."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

from towerkit.detect import Detections
from towerkit.detect.io import detections_frame, read_detections_csv, read_truth_csv, write_csv_atomic
from towerkit.detect.scores import match_frame, score_detections, score_files
from towerkit.errors import DataError


def test_matching_is_closest_first_and_gated_by_box_size():
    truth = np.array([[100.0, 100.0, 20.0, 6.0], [130.0, 100.0, 4.0, 2.0]])
    dets = np.array([[104.0, 100.0, 1, 1], [131.0, 101.0, 1, 1], [160.0, 100.0, 1, 1]])
    # truth 0 gates at 10 px (half its width), truth 1 at the 3 px minimum
    assert match_frame(truth, dets, 3.0) == [(1, 1), (0, 0)]
    assert match_frame(truth, dets[[2]], 3.0) == []
    assert match_frame(truth[:1], np.array([[111.0, 100.0, 1, 1]]), 3.0) == []  # 11 px > 10 px gate


def truth_table() -> pd.DataFrame:
    # camera c: frames 0-3 at 9 NM, 4-5 at 3 NM; frame 5 invisible
    dtt = [9.0, 9.0, 9.0, 9.0, 3.0, 3.0]
    return pd.DataFrame({
        "frame": range(6), "camera_id": "c", "dtt_nm": dtt, "visible": [1, 1, 1, 1, 1, 0],
        "true_x_px": [100.0] * 5 + [np.nan], "true_y_px": [50.0] * 5 + [np.nan],
        "true_w_px": [8.0] * 5 + [np.nan], "true_h_px": [3.0] * 5 + [np.nan],
    }).assign(visible=lambda t: t.visible.astype(bool))


def detections_table() -> pd.DataFrame:
    rows = [
        (0, Detections([[100.5, 50.0, 7.0, 3.0]])),  # error 0.5
        (1, Detections([[101.0, 50.0, 9.0, 3.0], [500.0, 50.0, 5.0, 2.0]])),  # error 1, plus a false one
        (2, Detections.empty()),  # a miss
        (3, Detections([[100.0, 52.0, 8.0, 3.0]])),  # error 2
        (4, Detections([[100.0, 50.0, 8.0, 4.0]])),  # error 0
        (5, Detections([[300.0, 300.0, 5.0, 5.0]])),  # invisible aircraft: false
        (9, Detections([[1.0, 1.0, 2.0, 2.0]])),  # frame not in the truth: ignored
    ]
    return detections_frame([(f, f / 30, "c", d) for f, d in rows])


def test_scores_per_distance_bin():
    scores = score_detections(detections_table(), truth_table())
    table = scores.table.set_index("bin_nm")
    assert scores.ignored_detections == 1
    far, near, every = table.loc["(8,10]"], table.loc["(2,4]"], table.loc["all"]
    assert (far.frames, far.visible, far.found, far.false_detections) == (4, 4, 3, 1)
    assert far.recall == pytest.approx(0.75) and far.precision == pytest.approx(0.75)
    assert far.centre_err_median_px == pytest.approx(1.0)
    assert far.centre_err_p95_px == pytest.approx(np.percentile([0.5, 1.0, 2.0], 95))
    assert far.w_err_median_px == pytest.approx(0.0)  # -1, +1, 0
    assert far.false_per_100_frames == pytest.approx(25.0)
    assert (near.frames, near.visible, near.found, near.false_detections) == (2, 1, 1, 1)
    assert (every.frames, every.found, every.false_detections) == (6, 4, 2)
    assert np.isnan(table.loc["(0,2]"].recall)


def test_visible_truth_without_a_box_is_a_data_error():
    truth = truth_table()
    truth.loc[0, "true_x_px"] = np.nan
    with pytest.raises(DataError, match="frame 0 camera c is visible but has no box"):
        score_detections(detections_table(), truth)


def test_csv_round_trip_and_file_checks(tmp_path):
    det_path, truth_path = tmp_path / "out" / "det.csv", tmp_path / "truth.csv"
    write_csv_atomic(detections_table(), det_path)
    truth_table().assign(visible=lambda t: t.visible.astype(int), scenario_id="s03").to_csv(truth_path, index=False)
    assert [p.name for p in det_path.parent.iterdir()] == ["det.csv"]  # no temporary file left behind
    umask = os.umask(0)
    os.umask(umask)
    assert det_path.stat().st_mode & 0o777 == 0o666 & ~umask  # an ordinary file, not a private temp file
    back = read_detections_csv(det_path)
    assert len(back) == 7 and back.frame.dtype == np.int64  # one row per box
    scores = score_files(det_path, truth_path, camera_id="c", scenario_id="s03")
    assert scores.table.set_index("bin_nm").loc["all"].found == 4
    with pytest.raises(DataError, match="no rows for camera 'd'"):
        score_files(det_path, truth_path, camera_id="d")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("frame,camera_id,visible\n0,c,1\n", "lacks column"),
        ("frame,camera_id,dtt_nm,visible,true_x_px,true_y_px,true_w_px,true_h_px\n0,c,9,1,abc,1,1,1\n",
         "row 2: true_x_px is 'abc', not a number"),
    ],
)
def test_bad_truth_files_name_the_problem(tmp_path, text, message):
    path = tmp_path / "truth.csv"
    path.write_text(text)
    with pytest.raises(DataError, match=message):
        read_truth_csv(path)


def test_truth_with_several_scenarios_needs_a_choice(tmp_path):
    path = tmp_path / "truth.csv"
    pd.concat([truth_table().assign(scenario_id=s) for s in ("s01", "s02")]).to_csv(path, index=False)
    with pytest.raises(DataError, match="several scenarios"):
        read_truth_csv(path)
    assert len(read_truth_csv(path, scenario_id="s02")) == 6
    with pytest.raises(DataError, match="does not exist"):
        read_truth_csv(tmp_path / "missing.csv")
