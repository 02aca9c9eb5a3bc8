"""The runtime over real (synthetic) mp4 feeds: feeds that end, stall or fail; detections CSV; torch blocked."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from towerkit.track.config import WHITE_FRACTION
from benchmarks.untrained_bundle import approach_boxes, make_run, write_clip
from .conftest import REPO

LONG, SHORT = 24, 12  # frames of camera 1 and of camera 2 (whose feed ends half-way)


@pytest.fixture(scope="module")
def setup(tmp_path_factory, registry):
    """A 3-D (height) bundle of a random model, and clips of the nominal approach for both cameras."""
    pytest.importorskip("torch")
    from towerkit.export import build_bundle

    root = tmp_path_factory.mktemp("runtime")
    run_dir = make_run(root / "run", registry, with_height=True)
    bundle_path = build_bundle(run_dir, root / "WSSS-02L.tkb").path
    clips = {}
    for camera_id, n in (("wsss-cam1", LONG), ("wsss-cam2", SHORT)):
        boxes = approach_boxes(registry, camera_id, n)
        clips[camera_id] = write_clip(root / f"{camera_id}.mp4", boxes[:, :2], boxes[:, 2], seed=len(clips))
    return {"root": root, "run": run_dir, "bundle": bundle_path, "clips": clips}


def _run(setup, out: Path, **kwargs):
    from towerkit.bundle import open_bundle
    from towerkit.runtime import RuntimeConfig, open_sink, run_video

    bundle = open_bundle(setup["bundle"])
    if kwargs.pop("mode", None) is not None:
        kwargs.setdefault("config", {})["detector"] = bundle.detector.model_copy(update={"mode": "tiled"})
    rows, warnings = [], []
    sink = open_sink(out, bundle.manifest.output.with_height)
    summary = run_video(bundle, setup["clips"], [sink], RuntimeConfig(**kwargs.pop("config", {})), warnings.append,
                        on_row=kwargs.pop("on_row", rows.append), **kwargs)
    return summary, rows, warnings


def test_feed_ending_half_way_leaves_complete_output_with_the_other_camera(setup, tmp_path):
    out = tmp_path / "tracks.csv"
    summary, rows, warnings = _run(setup, out)
    assert out.is_file() and not (tmp_path / "tracks.csv.partial").exists()
    table = pd.read_csv(out)
    assert list(table["frame"]) == list(range(LONG))
    assert list(table.columns[:7]) == ["frame", "t_s", "time_utc", "lat_deg", "lon_deg", "h_ell_m", "h_msl_m"]
    np.testing.assert_allclose(table["t_s"], np.arange(LONG) / 30.0, atol=1e-4)
    both, after = table[table["frame"] < SHORT], table[table["frame"] >= SHORT]
    assert (both["cameras"] == "wsss-cam1;wsss-cam2").all()
    assert (after["cameras"] == "wsss-cam1").all() and after["lat_deg"].notna().all()
    assert table["lat_deg"].between(1.2, 1.4).all() and table["lon_deg"].between(103.8, 104.1).all()
    assert (table["h_ell_m"] - table["h_msl_m"]).round(2).eq(round(setup_airport_n(), 2)).all()
    assert summary.dropped == {"wsss-cam2": f"frame {SHORT}: feed ended"}
    assert len(warnings) == 1 and "wsss-cam2 dropped at frame 12: feed ended" in warnings[0]
    assert summary.passes.get("roi", 0) > summary.passes.get("full", 0)  # tiling to acquire, then ROI


def setup_airport_n() -> float:
    from towerkit.descriptors import Registry

    return Registry.from_root(REPO).airport("WSSS").geoid_undulation_m


def test_detections_csv_gives_the_same_output_and_matches_torch(setup, tmp_path):
    """`towerkit detect` CSVs of the same clips replayed through the runtime give the video run's positions,
    and those equal the TorchPositioner's for the same boxes (both detect with full tiled passes, so both see
    exactly the same boxes)."""
    from towerkit.bundle import open_bundle
    from towerkit.detect.run import detect_video
    from towerkit.detect.spec import DetectorSpec
    from towerkit.runtime import RuntimeConfig, open_sink, run_detections
    from towerkit.train import TorchPositioner

    _, video_rows, _ = _run(setup, tmp_path / "video.csv", mode="tiled")
    parts = []
    for camera_id, clip in setup["clips"].items():
        detect_video(clip, camera_id, DetectorSpec(mode="tiled"), tmp_path / f"{camera_id}.csv")
        parts.append(pd.read_csv(tmp_path / f"{camera_id}.csv"))
    boxes = pd.concat(parts).sort_values(["frame", "camera_id"])
    boxes.to_csv(tmp_path / "boxes.csv", index=False)
    bundle = open_bundle(setup["bundle"])
    csv_rows = []
    run_detections(bundle, tmp_path / "boxes.csv", [open_sink(tmp_path / "replay.jsonl", True)],
                   RuntimeConfig(), on_row=csv_rows.append)
    assert [r.frame for r in csv_rows] == [r.frame for r in video_rows]
    assert [r.cameras for r in csv_rows] == [r.cameras for r in video_rows]
    for field in ("raw_lat_deg", "raw_lon_deg", "lat_deg", "lon_deg"):  # per frame, and the filtered track
        gap = max(abs(getattr(a, field) - getattr(b, field)) for a, b in zip(csv_rows, video_rows))
        assert gap < 1e-6, field  # the CSV keeps boxes to 1e-4 px
    first = boxes[boxes["frame"] == 0]
    chosen = {r.camera_id: (r.x_px, r.y_px, r.w_px, r.h_px) for r in first.sort_values("score").itertuples()}
    positioner = TorchPositioner.load(setup["run"])
    reference = positioner.predict(chosen)
    lat, lon, h_ell = positioner.frame.runway_to_geodetic(reference.along_m, reference.cross_m, reference.up_m)
    row = csv_rows[0]
    assert abs(lat - row.raw_lat_deg) < 1e-7 and abs(lon - row.raw_lon_deg) < 1e-7
    assert abs(h_ell - row.raw_h_ell_m) < 1e-3
    assert row.track == "init" and abs(row.lat_deg - row.raw_lat_deg) < 1e-9  # a new track starts at the estimate
    assert {r.track for r in csv_rows[1:]} <= {"tracking", "rejected"}
    untracked = []
    run_detections(bundle, tmp_path / "boxes.csv", [open_sink(tmp_path / "raw.csv", True, with_track=False)],
                   RuntimeConfig(track=False), on_row=untracked.append)
    assert [r.lat_deg for r in untracked] == [r.raw_lat_deg for r in csv_rows] and untracked[0].track is None
    assert "track" not in pd.read_csv(tmp_path / "raw.csv").columns
    from towerkit.runtime.tracking import bundle_tracker_config

    tracker, warning = bundle_tracker_config(bundle)  # the sigma table travels in the manifest's metrics
    assert warning is None and tracker.measurement.source == f"metrics.val (rms x{WHITE_FRACTION:g})"
    assert tracker.measurement.up_sigma_m is not None  # a height model: up sigma from the Euclidean error
    lines = (tmp_path / "replay.jsonl").read_text().splitlines()
    assert len(lines) == len(csv_rows) and json.loads(lines[0])["cameras"] == "wsss-cam1;wsss-cam2"


@pytest.fixture(scope="module")
def rendered(setup, registry):
    """Half a second of the approach from 3 NM rendered for both cameras (12:00), with a bird drawn into cam1's
    clip from frame 4 on: a darker blob 400 px from the aircraft that the contrast detector scores higher."""
    import cv2

    from towerkit.camera import CameraModel
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.sim.rendering.render import render_scenario
    from towerkit.sim.flight.trajectory import ApproachConfig, simulate_approach

    wsss = registry.airport("WSSS")
    trajectory = simulate_approach(wsss, "02L", ApproachConfig(), np.random.default_rng(3))
    approach = trajectory.slice(int(np.nonzero(trajectory.dtt_nm <= 3.0)[0][0]))
    cameras = [CameraModel.from_descriptor(registry.camera(c), wsss) for c in ("wsss-cam1", "wsss-cam2")]
    result = render_scenario(approach, cameras, aircraft_type("B738"), "12:00", setup["root"] / "rendered", max_seconds=0.5, seed=1)
    table = pd.read_csv(result.truth_csv)
    columns = ["true_x_px", "true_y_px", "true_w_px", "true_h_px"]
    truth = {c: rows[columns].to_numpy() for c, rows in table.groupby("camera_id")}
    capture = cv2.VideoCapture(str(result.videos["wsss-cam1"]))
    frames = [capture.read()[1] for _ in range(result.frames)]
    capture.release()
    clips = dict(result.videos)
    clips["wsss-cam1"] = setup["root"] / "rendered" / "wsss-cam1-bird.mp4"
    writer = cv2.VideoWriter(str(clips["wsss-cam1"]), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (1920, 1080))
    for i, frame in enumerate(frames):
        if i >= 4:
            x, y = (int(v) for v in truth["wsss-cam1"][i, :2] + [400 + 3 * i, -150])
            frame[y:y + 4, x:x + 10] = 20
        writer.write(frame)
    writer.release()
    return {"clips": clips, "truth": truth, "frames": result.frames}


@pytest.mark.parametrize("mode", [None, "tiled"])
def test_detect_and_run_choose_the_same_boxes_on_a_rendered_clip(setup, rendered, tmp_path, mode):
    """`towerkit detect --bundle B` and `towerkit run --bundle B` build the same detection stage from the bundle's
    detector.json (its roi mode, or --mode tiled for both): the boxes detect chose (--chosen) replayed through the
    runtime give exactly the video run's positions, and so do all of detect's boxes replayed; the chosen box is
    the aircraft, never the bird that outscores it."""
    from towerkit.bundle import open_bundle
    from towerkit.runtime import RuntimeConfig, open_sink, run_detections, run_video

    every, chosen = [], []
    for camera_id, clip in rendered["clips"].items():
        args = ["detect", str(clip), "--camera", camera_id, "--bundle", str(setup["bundle"]),
                "--out", str(tmp_path / f"all-{camera_id}.csv"), "--chosen", str(tmp_path / f"chosen-{camera_id}.csv"),
                *(["--mode", mode] if mode else [])]
        result = subprocess.run([str(Path(sys.executable).with_name("towerkit")), *args], capture_output=True, text=True)
        assert result.returncode == 0, result.stderr
        assert ("roi, mean of 6 frames" if mode is None else "tiled, mean of 6 frames") in result.stdout
        every.append(pd.read_csv(tmp_path / f"all-{camera_id}.csv"))
        chosen.append(pd.read_csv(tmp_path / f"chosen-{camera_id}.csv"))
    for name, parts in (("all", every), ("chosen", chosen)):
        table = pd.concat(parts).sort_values(["frame", "camera_id"], kind="stable")
        table.to_csv(tmp_path / f"{name}.csv", index=False)
    picked = pd.concat(chosen)
    n = rendered["frames"]
    assert picked.groupby("camera_id").size().to_dict() == {"wsss-cam1": n, "wsss-cam2": n}  # one box every frame
    for row in picked.itertuples():  # the aircraft every frame (its box within a few px of the truth), not the bird
        true = rendered["truth"][row.camera_id][row.frame]
        assert np.hypot(row.x_px - true[0], row.y_px - true[1]) < 5.0, row
    birds = pd.concat(every).query("camera_id == 'wsss-cam1'").groupby("frame").size()
    assert (birds.loc[4:] == (2 if mode == "tiled" else 1)).all()  # a full pass each frame sees the bird; ROI does not

    bundle = open_bundle(setup["bundle"])
    config = RuntimeConfig(track=False, detector=bundle.detector.overridden(mode=mode) if mode else None)
    video_rows, replays = [], {"all": [], "chosen": []}
    run_video(bundle, rendered["clips"], [open_sink(tmp_path / "video.csv", True)], config, lambda m: None,
              on_row=video_rows.append)
    for name, rows in replays.items():
        run_detections(bundle, tmp_path / f"{name}.csv", [open_sink(tmp_path / f"replay-{name}.csv", True)], config,
                       on_row=rows.append)
    assert len(video_rows) == n and all(r.cameras == ("wsss-cam1", "wsss-cam2") for r in video_rows)
    for name, rows in replays.items():
        assert [(r.frame, r.cameras) for r in rows] == [(r.frame, r.cameras) for r in video_rows], name
        for field in ("lat_deg", "lon_deg", "h_ell_m"):
            gap = max(abs(getattr(a, field) - getattr(b, field)) for a, b in zip(rows, video_rows))
            assert gap < (1e-3 if field == "h_ell_m" else 1e-7), (name, field, gap)  # the CSV keeps 1e-4 px


def test_runtime_keeps_runway_metres_until_one_wgs84_conversion_per_frame_set(setup, tmp_path, registry, monkeypatch):
    """Over a detections CSV on a real bundle: the track filter receives exactly the positioner's runway metres,
    and each frame-set with a position is converted to WGS84 once (the shown and the raw position together)."""
    from towerkit.bundle import open_bundle
    from towerkit.bundle.inference import OnnxPositioner
    from towerkit.geo import RunwayFrame
    from towerkit.runtime import RuntimeConfig, open_sink, run_detections
    from towerkit.track import Tracker

    lines = []
    for camera_id, n in (("wsss-cam1", 12), ("wsss-cam2", 6)):
        for frame, (x, y, w, h) in enumerate(approach_boxes(registry, camera_id, n)):
            if frame not in (4, 5):  # two frame-sets nobody detected: the track coasts through them
                lines.append({"frame": frame, "t_s": frame / 30.0, "camera_id": camera_id, "x_px": x, "y_px": y,
                              "w_px": w, "h_px": h, "score": 0.9})
    pd.DataFrame(lines).to_csv(tmp_path / "boxes.csv", index=False)
    estimates, measurements, conversions = [], [], []
    predict_batch, step, convert = OnnxPositioner.predict_batch, Tracker.step, RunwayFrame.runway_to_geodetic
    monkeypatch.setattr(OnnxPositioner, "predict_batch",
                        lambda self, *a, **k: estimates.append(predict_batch(self, *a, **k)) or estimates[-1])
    monkeypatch.setattr(Tracker, "step", lambda self, t, z: measurements.append(z) or step(self, t, z))
    monkeypatch.setattr(RunwayFrame, "runway_to_geodetic",
                        lambda self, *a: conversions.append(np.size(a[0])) or convert(self, *a))
    bundle = open_bundle(setup["bundle"])
    rows = []
    run_detections(bundle, tmp_path / "boxes.csv", [open_sink(tmp_path / "t.csv", True)], RuntimeConfig(),
                   lambda m: None, on_row=rows.append)
    assert len(rows) == len(estimates) == len(measurements) == 12
    for positions, z, row in zip(estimates, measurements, rows):
        if row.frame in (4, 5):
            assert not positions.located[0] and z is None and row.track == "coast" and row.raw_lat_deg is None
        else:
            assert z is not None and np.array_equal(z, positions.runway_m[0])  # along, cross, up as estimated
            assert z.shape == (3,) and row.cameras == positions[0].cameras_used
    assert conversions == [2 if row.raw_lat_deg is not None else 1 for row in rows]  # one call per frame-set
    untracked = []
    conversions.clear()
    run_detections(bundle, tmp_path / "boxes.csv", [open_sink(tmp_path / "raw.csv", True, with_track=False)],
                   RuntimeConfig(track=False), lambda m: None, on_row=untracked.append)
    assert conversions == [1] * 10  # frame-sets without a position are not converted
    frame = bundle.runway_frame()
    for positions, row in zip(estimates[-12:], untracked):
        assert row.located == bool(positions.located[0])
        if row.located:  # the row is the estimate, converted once
            lat, lon, h_ell = convert(frame, *positions.runway_m[0])
            assert (row.along_m, row.cross_m) == (positions.along_m[0], positions.cross_m[0])
            assert (row.lat_deg, row.lon_deg, row.h_ell_m) == (float(lat), float(lon), float(h_ell))
            assert row.h_msl_m == row.h_ell_m - bundle.airport.geoid_undulation_m
            assert row.dtt_nm == float(frame.distance_to_touchdown_nm(row.along_m))


class _Frames:
    """A FrameSource over decoded frames that stalls (blocks) or raises after `good` frames."""

    def __init__(self, frames, good: int, then: str) -> None:
        self.frames, self.good, self.then, self.index = frames, good, then, 0
        self.released = threading.Event()

    def read(self):
        if self.index >= self.good:
            if self.then == "stall":
                self.released.wait(10.0)
                return False, None
            if self.then == "error":
                raise OSError("camera link lost")
            return False, None
        self.index += 1
        return True, self.frames[self.index - 1]

    def release(self) -> None:
        self.released.set()


def _decode(path: Path, n: int) -> list[np.ndarray]:
    import cv2

    capture = cv2.VideoCapture(str(path))
    frames = [capture.read()[1] for _ in range(n)]
    capture.release()
    return frames


@pytest.mark.parametrize("failure, reason", [("stall", "no frame for 0.3 s (feed stalled)"),
                                             ("error", "feed error: OSError: camera link lost")])
def test_stalled_or_failing_feed_is_dropped_and_the_other_goes_on(setup, tmp_path, failure, reason):
    from towerkit.bundle import open_bundle
    from towerkit.runtime import RuntimeConfig, open_sink, run_sources

    frames1 = _decode(setup["clips"]["wsss-cam1"], 10)
    frames2 = _decode(setup["clips"]["wsss-cam2"], 4)
    bundle = open_bundle(setup["bundle"])
    warnings = []
    out = tmp_path / "tracks.geojson"
    sources = {"wsss-cam1": _Frames(frames1, 10, "end"), "wsss-cam2": _Frames(frames2, 4, failure)}
    summary = run_sources(bundle, sources, [open_sink(out, True)], RuntimeConfig(stall_timeout_s=0.3), warnings.append)
    assert summary.frames == 10 and summary.dropped == {"wsss-cam2": f"frame 4: {reason}"}
    assert warnings == [f"camera wsss-cam2 dropped at frame 4: {reason}; continuing with wsss-cam1"]
    features = [f for f in json.loads(out.read_text())["features"] if f["geometry"]["type"] == "Point"]
    assert [f["properties"]["frame"] for f in features] == list(range(10))
    assert [f["properties"]["n_cameras"] for f in features] == [2] * 4 + [1] * 6
    assert all(len(f["geometry"]["coordinates"]) == 3 for f in features)
    if failure == "error":  # a failed source is released by its reader; a stalled one is still blocked in read()
        assert sources["wsss-cam2"].released.wait(2.0)
    assert summary.wall_s < 5.0
    sources["wsss-cam2"].released.set()  # let the stalled reader thread finish


def test_interrupted_run_keeps_every_row_and_partial_is_always_valid(setup, tmp_path):
    out = tmp_path / "tracks.geojson"
    seen = []

    def on_row(row):
        features = json.loads((tmp_path / "tracks.geojson.partial").read_text())["features"]
        seen.append(sum(f["geometry"]["type"] == "Point" for f in features))
        if len(seen) == 5:
            raise KeyboardInterrupt

    from towerkit.bundle import open_bundle
    from towerkit.runtime import open_sink, run_video

    bundle = open_bundle(setup["bundle"])
    notes = []
    with pytest.raises(KeyboardInterrupt):
        run_video(bundle, setup["clips"], [open_sink(out, True)], notify=notes.append, on_row=on_row)
    assert seen == [1, 2, 3, 4, 5]  # the partial file parsed after every row
    assert not out.exists()  # an interrupted run never takes the final name
    features = json.loads((tmp_path / "tracks.geojson.partial").read_text())["features"]
    assert sum(f["geometry"]["type"] == "Point" for f in features) == 5
    assert notes[-1].startswith("run stopped after 5 frame-sets (interrupted); incomplete output kept in ")


def test_annotated_video(setup, tmp_path):
    import cv2

    out = tmp_path / "annotated.mp4"
    from towerkit.geo import RunwayFrame

    frame = RunwayFrame.of(__import__("towerkit.descriptors", fromlist=["Registry"]).Registry.from_root(REPO).airport("WSSS"), "02L")
    lat, lon, h = (float(v) for v in frame.runway_to_geodetic(-11000.0, 0.0, 580.0))
    summary, rows, _ = _run(setup, tmp_path / "t.csv", annotate=out, config={"max_frames": 6},
                            truth={i: (lat, lon, h) for i in range(6)})
    capture = cv2.VideoCapture(str(out))
    size = (capture.get(cv2.CAP_PROP_FRAME_WIDTH), capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
    count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
    ok, first = capture.read()
    capture.release()
    assert summary.frames == 6 and count == 6 and size == (1920.0, 540.0 + 56.0) and ok
    banner = first[540:]
    magenta = (banner[..., 0] > 200) & (banner[..., 1] < 120) & (banner[..., 2] > 200)
    cyan = (banner[..., 0] > 200) & (banner[..., 1] > 180) & (banner[..., 2] < 80)
    assert magenta[:28].any() and cyan[28:].any()  # PRED line, then the GT line


BLOCK_TORCH = textwrap.dedent("""
    import importlib.abc, sys
    class BlockTorch(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name == "torch" or name.startswith("torch."):
                raise ImportError("torch is blocked in this test")
    sys.meta_path.insert(0, BlockTorch())
    from towerkit.cli.main import app
    for args in ({args}):
        try:
            app(list(args), standalone_mode=False)
        except SystemExit as exc:
            assert not exc.code, exc.code
    print("LOADED", sorted(m for m in sys.modules if m.split(".")[0] in ("torch", "onnxruntime", "cv2")), file=sys.stderr)
""")


def test_runtime_and_verify_run_with_torch_blocked(setup):
    clips = setup["clips"]
    commands = [
        ["bundle", "verify", str(setup["bundle"])],
        ["run", "--bundle", str(setup["bundle"]), "--video", f"wsss-cam1={clips['wsss-cam1']}",
         "--video", f"wsss-cam2={clips['wsss-cam2']}", "--out", "-", "--max-frames", "8"],
    ]
    code = BLOCK_TORCH.format(args=", ".join(repr(tuple(c)) for c in commands))
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    loaded = next(line for line in result.stderr.splitlines() if line.startswith("LOADED"))
    assert "'torch'" not in loaded and "'onnxruntime'" in loaded
    rows = [json.loads(line) for line in result.stdout.splitlines() if line.startswith("{")]
    assert [r["frame"] for r in rows] == list(range(8)) and all(r["lat_deg"] is not None for r in rows)
    assert set(rows[0]) >= {"frame", "t_s", "lat_deg", "lon_deg", "h_ell_m", "dtt_nm", "cameras", "latency_ms"}


def test_detector_override_oracle_gives_exactly_the_torch_positions(setup, tmp_path, registry):
    """With the oracle (noise off) on the clips' true boxes, every runtime row equals the TorchPositioner's
    prediction for those boxes: the ONNX bundle, the box choice and the geodesy add nothing."""
    from towerkit.bundle import open_bundle
    from towerkit.detect.spec import DetectorSpec
    from towerkit.runtime import RuntimeConfig, open_sink, run_video
    from towerkit.train import TorchPositioner

    truth_rows, boxes = [], {}
    for camera_id, n in (("wsss-cam1", LONG), ("wsss-cam2", SHORT)):
        boxes[camera_id] = approach_boxes(registry, camera_id, n)
        for frame, (x, y, w, h) in enumerate(boxes[camera_id]):
            truth_rows.append({"frame": frame, "camera_id": camera_id, "dtt_nm": 6.0, "visible": 1,
                               "true_x_px": x, "true_y_px": y, "true_w_px": w, "true_h_px": h})
    pd.DataFrame(truth_rows).to_csv(tmp_path / "truth.csv", index=False)
    oracle = DetectorSpec(backend="oracle", mode="direct", settings={"noise": "none"},
                          camera_settings={c: {"truth_csv": str(tmp_path / "truth.csv"), "camera_id": c} for c in boxes})
    bundle = open_bundle(setup["bundle"])
    rows = []
    run_video(bundle, setup["clips"], [open_sink(tmp_path / "t.csv", True)], RuntimeConfig(detector=oracle),
              lambda m: None, on_row=rows.append)
    positioner = TorchPositioner.load(setup["run"])
    assert len(rows) == LONG
    for row in rows:
        given = {c: tuple(b[row.frame]) for c, b in boxes.items() if row.frame < len(b)}
        want = positioner.predict(given)
        lat, lon, h_ell = positioner.frame.runway_to_geodetic(want.along_m, want.cross_m, want.up_m)
        assert row.cameras == tuple(sorted(given)) == want.cameras_used
        assert abs(row.raw_lat_deg - lat) < 1e-7 and abs(row.raw_lon_deg - lon) < 1e-7
        assert abs(row.raw_h_ell_m - h_ell) < 1e-2


def test_run_failing_before_the_first_frame_leaves_no_output(setup, tmp_path):
    from towerkit.bundle import open_bundle
    from towerkit.errors import DataError
    from towerkit.runtime import open_sink, run_detections, run_sources, run_video

    bundle = open_bundle(setup["bundle"])
    out = tmp_path / "tracks.csv"
    with pytest.raises(DataError, match=r"camera\(s\) \['wsss-cam9'\] are not in the bundle"):
        run_video(bundle, {"wsss-cam9": setup["clips"]["wsss-cam1"]}, [open_sink(out, True)])
    with pytest.raises(DataError, match="no such file"):
        run_video(bundle, {"wsss-cam1": tmp_path / "missing.mp4"}, [open_sink(out, True)])
    small = [np.zeros((108, 192, 3), np.uint8)] * 3
    with pytest.raises(DataError, match="frames are 192x108 px but the camera descriptor says 1920x1080"):
        run_sources(bundle, {"wsss-cam1": _Frames(small, 3, "end")}, [open_sink(out, True)])
    (tmp_path / "boxes.csv").write_text("frame,t_s,camera_id,x_px,y_px,w_px,h_px,score\n0,0,cam-x,1,1,5,2,0.9\n")
    with pytest.raises(DataError, match="not in the bundle"):
        run_detections(bundle, tmp_path / "boxes.csv", [open_sink(out, True)])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["boxes.csv"]
