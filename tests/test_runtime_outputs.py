"""Runtime outputs (CSV / GeoJSON / JSON lines, valid at every row), box choice, and the detections CSV reader."""

from __future__ import annotations

import io
import json

import numpy as np
import pandas as pd
import pytest

from towerkit.errors import DataError
from towerkit.detect.roi import BoxSelector
from towerkit.runtime.replay import DetectionReplay
from towerkit.runtime.outputs import CsvSink, GeoJsonSink, JsonLinesSink, PositionRow, open_sink


def _row(frame: int, located: bool = True, height: bool = False) -> PositionRow:
    if not located:
        return PositionRow(frame, frame / 30, None, None, None, None, None, None, None, (), 0.5)
    return PositionRow(frame, frame / 30, 1.3 + frame * 1e-5, 103.95, 300.0 if height else None,
                       283.0 if height else None, -9000.0 + frame, 1.5, 5.01, ("cam-a", "cam-b"), 2.25)


def test_csv_partial_is_readable_after_every_row_and_renamed_at_close(tmp_path):
    out = tmp_path / "tracks.csv"
    sink = CsvSink(out, with_height=False)
    for frame in range(3):
        sink.write(_row(frame, located=frame != 1))
        table = pd.read_csv(tmp_path / "tracks.csv.partial")
        assert len(table) == frame + 1
    assert not out.exists()
    sink.close()
    table = pd.read_csv(out, keep_default_na=True)
    assert list(table.columns) == ["frame", "t_s", "time_utc", "lat_deg", "lon_deg", "along_m", "cross_m", "dtt_nm",
                                   "n_cameras", "cameras", "camera_status", "latency_ms", "raw_lat_deg", "raw_lon_deg",
                                   "track", "provisional", "track_id", "along_sigma_m", "cross_sigma_m", "gs_kt",
                                   "gs_sigma_kt", "tt_threshold_s", "tt_threshold_sigma_s", "smooth_lag_s"]
    assert np.isnan(table.loc[1, "lat_deg"]) and table.loc[1, "n_cameras"] == 0
    assert table.loc[2, "cameras"] == "cam-a;cam-b" and table.loc[2, "lat_deg"] == pytest.approx(1.30002)
    assert not (tmp_path / "tracks.csv.partial").exists()


def test_csv_without_the_track_filter_has_no_track_columns(tmp_path):
    sink = CsvSink(tmp_path / "t.csv", with_height=True, with_track=False)
    sink.write(_row(0, height=True))
    sink.close()
    assert list(pd.read_csv(tmp_path / "t.csv").columns)[-4:] == ["n_cameras", "cameras", "camera_status", "latency_ms"]


def test_geojson_is_valid_json_after_every_row(tmp_path):
    out = tmp_path / "tracks.geojson"
    sink = GeoJsonSink(out, with_height=True, properties={"airport": "WSSS"})
    partial = tmp_path / "tracks.geojson.partial"
    assert json.loads(partial.read_text())["features"] == []
    for frame in range(4):
        sink.write(_row(frame, located=frame != 2, height=True))
        document = json.loads(partial.read_text())
        assert len(document["features"]) == frame + (frame < 2)
    sink.close()
    document = json.loads(out.read_text())
    assert document["type"] == "FeatureCollection" and document["properties"] == {"airport": "WSSS"}
    first = document["features"][0]
    assert first["geometry"] == {"type": "Point", "coordinates": [103.95, 1.3, 300.0]}  # lon, lat, ellipsoidal h
    assert first["properties"]["h_msl_m"] == 283.0 and "lat_deg" not in first["properties"]
    assert [f["properties"]["frame"] for f in document["features"]] == [0, 1, 3]


def test_json_lines_to_a_stream_with_nulls():
    stream = io.StringIO()
    sink = JsonLinesSink(stream, with_height=False)
    sink.write(_row(0))
    sink.write(_row(1, located=False))
    sink.close()
    first, second = (json.loads(line) for line in stream.getvalue().splitlines())
    assert first["lat_deg"] == pytest.approx(1.3) and first["cameras"] == "cam-a;cam-b"
    assert second["lat_deg"] is None and second["n_cameras"] == 0 and "h_ell_m" not in second


def test_open_sink_by_suffix(tmp_path):
    assert isinstance(open_sink(tmp_path / "a.csv", False), CsvSink)
    assert isinstance(open_sink(tmp_path / "a.geojson", False), GeoJsonSink)
    assert isinstance(open_sink("-", False), JsonLinesSink)
    with pytest.raises(DataError, match=r"unknown format '.txt'"):
        open_sink(tmp_path / "a.txt", False)


def test_box_selector_keeps_the_tracked_aircraft():
    selector = BoxSelector(gate_px=20.0)
    assert selector.choose(np.zeros((0, 4)), np.zeros(0)) is None
    assert selector.choose(np.array([[100, 100, 10, 4], [500, 300, 12, 5]]), np.array([0.9, 0.5])) == 0
    # a stronger distractor far away does not steal the track; the nearby box continues it
    assert selector.choose(np.array([[800, 50, 20, 8], [104, 101, 10, 4]]), np.array([0.99, 0.4])) == 1
    assert list(selector.predict()[:2]) == [108, 102]  # constant velocity: where ROI mode looks next
    # lost for good (nothing within the gate): the strongest box wins
    assert selector.choose(np.array([[900, 900, 9, 3], [700, 700, 9, 3]]), np.array([0.2, 0.6])) == 1
    assert list(selector.predict()[:2]) == [700, 700]  # a new track starts without velocity


def test_replay_streams_frames_in_order_and_reports_bad_rows(tmp_path):
    good = tmp_path / "boxes.csv"
    good.write_text("frame,t_s,camera_id,x_px,y_px,w_px,h_px,score\n"
                    "0,0.0,cam-a,10,20,5,2,0.9\n2,0.0667,cam-b,11,21,5,2,0.8\n0,0.0,cam-a,50,20,5,2,0.4\n")
    warnings = []
    frames = list(DetectionReplay(good, 30.0, notify=warnings.append))
    assert [f.frame for f in frames] == [0, 2]  # the late row of frame 0 is put back in order, with one warning
    assert frames[0].cameras["cam-a"][0].shape == (2, 4) and list(frames[1].cameras) == ["cam-b"]
    assert len(warnings) == 1 and "row 4: frame 0 after frame 2" in warnings[0]

    def fails(text: str, match: str) -> None:
        bad = tmp_path / "bad.csv"
        bad.write_text("frame,t_s,camera_id,x_px,y_px,w_px,h_px,score\n" + text)
        with pytest.raises(DataError, match=match):
            list(DetectionReplay(bad, 30.0, notify=warnings.append))

    fails("0,0.0,cam-a,10,twenty,5,2,0.9\n", r"bad.csv: row 2: y_px is 'twenty', not a number")
    fails("1e20,0.0,cam-a,10,20,5,2,0.9\n", r"row 2: frame 1e\+20 is beyond the limit 1e\+09")
    fails("0,0.0,cam-a,10,20,5,2,0.9\n2000000,66666.7,cam-a,10,20,5,2,0.9\n",
          r"row 3: frame 2000000 follows frame 0: a gap of 66666.7 s without rows \(limit 60 s\)")
    fails("0,0.0,,10,20,5,2,0.9\n", "row 2: camera_id is empty")
    fails("0,0.5,cam-a,10,20,5,2,0.9\n1,0.4,cam-a,10,20,5,2,0.9\n", "row 3: t_s 0.4 of camera cam-a is not after")
    fails("0,0.0,cam-a,10,20,0,2,0.9\n", "row 2: w_px and h_px must be > 0")
    fails("0,0.0,cam-a,10,20,5,2,nan\n", "row 2: score is 'nan', not a finite number")
    fails("0,0.0,cam-a," + "9" * 5000 + ",20,5,2,0.9\n", "row 2: line longer than 4096 characters")
    fails("0,0.0,cam-a,x" + "9" * 3000 + ",20,5,2,0.9\n", r"x_px is 'x9{39}'\.\.\. \(3001 characters\), not a number")
    missing = tmp_path / "missing.csv"
    missing.write_text("frame,camera_id,x_px\n0,a,1\n")
    with pytest.raises(DataError, match="lacks column"):
        DetectionReplay(missing, 30.0)