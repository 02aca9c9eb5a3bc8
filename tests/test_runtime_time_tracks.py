"""Issue 14 item 5 outputs, through the real `towerkit run` CLI on a real bundle: `time_utc` from `--start-time`,
`track_id` per arrival (a new id after a gap the track filter cannot coast over), one RFC 7946 LineString per
track in GeoJSON, and several `--detections` files (one per camera) merged by time."""

from __future__ import annotations

import json
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from benchmarks.untrained_bundle import approach_boxes, make_run

pytest.importorskip("torch")

from towerkit.export import build_bundle  # noqa: E402
from towerkit.cli.main import app  # noqa: E402
from towerkit.errors import DataError  # noqa: E402

runner = CliRunner()
FPS = 30.0  # the WSSS cameras' descriptor rate
# two arrivals: frames 0-59, then (after 4 s without boxes: longer than the filter's 2 s coast) frames 180-239
ARRIVALS = (range(0, 60), range(180, 240))
START = "2026-12-16T08:30:00Z"


@pytest.fixture(scope="module")
def site(tmp_path_factory, registry) -> Path:
    root = tmp_path_factory.mktemp("outputs")
    build_bundle(make_run(root / "run", registry), root / "b.tkb")
    per_camera = {}
    for camera_id in ("wsss-cam1", "wsss-cam2"):
        rows = []
        for arrival in ARRIVALS:
            boxes = approach_boxes(registry, camera_id, len(arrival), start_nm=5.0)
            rows += [{"frame": f, "t_s": f / FPS, "camera_id": camera_id, "x_px": b[0], "y_px": b[1], "w_px": b[2],
                      "h_px": b[3], "score": 0.9} for f, b in zip(arrival, boxes)]
        per_camera[camera_id] = pd.DataFrame(rows)
        per_camera[camera_id].to_csv(root / f"{camera_id}.csv", index=False)
    pd.concat(per_camera.values()).sort_values(["frame", "camera_id"]).to_csv(root / "both.csv", index=False)
    return root


def run(*args: str) -> str:
    result = runner.invoke(app, ["run", *args], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


@pytest.fixture(scope="module")
def merged(site: Path) -> pd.DataFrame:
    run("--bundle", str(site / "b.tkb"), "--detections", str(site / "wsss-cam1.csv"), "--detections",
        str(site / "wsss-cam2.csv"), "--out", str(site / "merged.csv"), "--start-time", START)
    return pd.read_csv(site / "merged.csv")


def test_two_files_merged_by_time_give_the_rows_of_one_merged_file(site: Path, merged: pd.DataFrame):
    run("--bundle", str(site / "b.tkb"), "--detections", str(site / "both.csv"), "--out", str(site / "one.csv"))
    one = pd.read_csv(site / "one.csv")
    assert len(merged) == len(one) == 240 and (merged.frame == np.arange(240)).all()
    assert set(merged.cameras.dropna()) == {"wsss-cam1;wsss-cam2"}
    pd.testing.assert_frame_equal(merged.drop(columns=["latency_ms", "time_utc"]), one.drop(columns=["latency_ms", "time_utc"]))
    assert one.time_utc.isna().all()  # a file without --start-time has no absolute time


def test_time_utc_is_the_start_time_plus_t_s(merged: pd.DataFrame):
    out = merged
    start = datetime(2026, 12, 16, 8, 30, tzinfo=timezone.utc)
    expected = [(start + timedelta(milliseconds=round(f * 1000 / FPS))).isoformat(timespec="milliseconds")
                .replace("+00:00", "Z") for f in out.frame]  # frame / fps, to the nearest millisecond
    assert list(out.time_utc) == expected
    assert out.time_utc.iloc[181] == "2026-12-16T08:30:06.033Z"
    for value in out.time_utc:  # ISO 8601, UTC
        assert datetime.fromisoformat(value.replace("Z", "+00:00")).utcoffset() == timedelta(0)


def test_a_new_arrival_gets_a_new_track_id_and_each_track_a_line_string(site: Path, merged: pd.DataFrame):
    run("--bundle", str(site / "b.tkb"), "--detections", str(site / "wsss-cam1.csv"), "--detections",
        str(site / "wsss-cam2.csv"), "--out", str(site / "tracks.geojson"), "--start-time", START)
    document = json.loads((site / "tracks.geojson").read_text())
    points = [f for f in document["features"] if f["geometry"]["type"] == "Point"]
    lines = [f for f in document["features"] if f["geometry"]["type"] == "LineString"]
    assert len(points) + len(lines) == len(document["features"])
    ids = {p["properties"]["frame"]: p["properties"]["track_id"] for p in points}
    first = {ids[f] for f in ARRIVALS[0] if f in ids}
    second = {ids[f] for f in ARRIVALS[1] if f in ids}
    assert first and second and max(first) < min(second)  # the second arrival is another track
    news = [p["properties"]["frame"] for p in points if p["properties"]["track"] == "init"]
    assert 0 in news and ARRIVALS[1][0] in news
    for track_id in {*first, *second}:  # one line per track, its points in frame order
        members = [p for p in points if p["properties"]["track_id"] == track_id]
        line = [ln for ln in lines if ln["properties"]["track_id"] == track_id]
        if len(members) < 2:
            assert not line
            continue
        assert len(line) == 1 and line[0]["properties"]["n_points"] == len(members)
        assert line[0]["geometry"]["coordinates"] == [p["geometry"]["coordinates"] for p in members]
        assert line[0]["properties"]["first_frame"] == members[0]["properties"]["frame"]
        assert line[0]["properties"]["last_time_utc"] == members[-1]["properties"]["time_utc"]
    lon, lat = lines[0]["geometry"]["coordinates"][0][:2]  # RFC 7946: longitude first
    assert 103.9 < lon < 104.1 and 1.2 < lat < 1.5
    by_frame = merged.set_index("frame").track_id  # the CSV numbers its rows the same way
    assert all(by_frame[f] == ids[f] for f in ids)
    assert merged.track_id[merged.track == "lost"].isna().all() and (merged.track == "lost").any()


def test_a_camera_in_two_files_and_a_start_time_without_zone_are_refused(site: Path, tmp_path: Path):
    result = runner.invoke(app, ["run", "--bundle", str(site / "b.tkb"), "--detections", str(site / "both.csv"),
                                 "--detections", str(site / "wsss-cam2.csv"), "--out", str(tmp_path / "x.csv")])
    assert isinstance(result.exception, DataError)
    message = str(result.exception)
    assert "wsss-cam2" in message and "both.csv" in message and "wsss-cam2.csv" in message
    assert not (tmp_path / "x.csv").exists()
    result = runner.invoke(app, ["run", "--bundle", str(site / "b.tkb"), "--detections", str(site / "both.csv"),
                                 "--out", str(tmp_path / "y.csv"), "--start-time", "2026-12-16T08:30:00"])
    assert isinstance(result.exception, DataError) and "time zone" in str(result.exception)
