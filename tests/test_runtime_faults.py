"""A runtime a tower can leave running (issue 16), each case on the real runtime: faulty detector plugins (a real
distribution on sys.path), a wild first box, bundles that lie, inputs that would make endless runs, outputs that
would clobber, SIGINT / SIGTERM mid-run, duplicate YAML keys, byte-identical outputs."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmarks.untrained_bundle import approach_boxes, make_run, write_clip
from .conftest import REPO
from .test_detect_registry import make_dist

pytest.importorskip("torch")

TOWERKIT = Path(sys.executable).with_name("towerkit")
FRAMES = 16
CAMERAS = ("wsss-cam1", "wsss-cam2")

FAULTY = '''
import time
from pathlib import Path

import numpy as np

from towerkit.detect import Detections
from towerkit.detect.protocol import DetectorInfo
from towerkit.detect.registry import create_detector


class Faulty:
    """The oracle (when given a truth CSV) with a fault: `behaviour` says which."""

    def __init__(self, behaviour, inner, marker):
        self.info = DetectorInfo(name="faulty")
        self.behaviour, self.inner, self.marker, self.calls = behaviour, inner, marker, 0

    def __call__(self, frame):
        found = self.inner(frame) if self.inner is not None else Detections(np.zeros((0, 4)))
        call, self.calls = self.calls, self.calls + 1
        if self.behaviour == "raise_once" and call == 3:
            raise RuntimeError("backend bug at frame 3")
        if self.behaviour == "garbage":
            return [None, "box", np.full((1, 4), np.nan), {"x": 1.0}][call % 4]
        if self.behaviour == "bad_boxes":
            extra = np.array([[1e30, 5.0, 10.0, 4.0], [-1e6, -1e6, 10.0, 4.0]])
            return Detections(np.vstack([found.xywh, extra]), np.concatenate([found.score, [0.99, 0.99]]))
        if self.behaviour == "hang_once" and call == 3:
            time.sleep(20)
        if self.behaviour == "hang":
            if self.marker:
                Path(self.marker).write_text("hanging")
            ends = time.monotonic() + 60
            while time.monotonic() < ends:  # a busy loop: it never sleeps, never returns
                pass
        return found


def create(behaviour="none", marker="", **oracle):
    return Faulty(behaviour, create_detector("oracle", **oracle) if oracle else None, marker)
'''


@pytest.fixture(scope="module")
def setup(tmp_path_factory, registry):
    """A 3-D bundle of a random model, clips and truth of both cameras, a detections CSV of the same boxes, and
    the faulty-plugin distribution (not yet on sys.path)."""
    from towerkit.export import build_bundle

    root = tmp_path_factory.mktemp("faults")
    bundle = build_bundle(make_run(root / "run", registry, with_height=True), root / "WSSS-02L.tkb").path
    clips, truth, rows = {}, [], []
    for i, camera_id in enumerate(CAMERAS):
        boxes = approach_boxes(registry, camera_id, 400)
        clips[camera_id] = write_clip(root / f"{camera_id}.mp4", boxes[:FRAMES, :2], boxes[:FRAMES, 2], seed=i)
        for frame, (x, y, w, h) in enumerate(boxes):
            truth.append({"frame": frame, "camera_id": camera_id, "dtt_nm": 6.0, "visible": 1,
                          "true_x_px": x, "true_y_px": y, "true_w_px": w, "true_h_px": h})
            rows.append({"frame": frame, "t_s": round(frame / 30.0, 4), "camera_id": camera_id, "x_px": x, "y_px": y,
                         "w_px": w, "h_px": h, "score": 0.9})
    pd.DataFrame(truth).to_csv(root / "truth.csv", index=False)
    boxes_csv = root / "boxes.csv"
    pd.DataFrame(rows).sort_values(["frame", "camera_id"]).to_csv(boxes_csv, index=False)
    plugin = root / "plugin"
    make_dist(plugin, "towerkit-test-faulty", {"faulty": "towerkit_test_faulty:create",
                                               "exiting": "towerkit_test_exiting:create"},
              {"towerkit_test_faulty": FAULTY, "towerkit_test_exiting": "import sys\nsys.exit(3)\n"})
    return {"root": root, "bundle": bundle, "clips": clips, "truth": root / "truth.csv", "boxes": boxes_csv,
            "plugin": plugin}


@pytest.fixture()
def faulty(setup, monkeypatch):
    """The faulty plugin installed (its distribution on sys.path) for this test only."""
    from towerkit.detect.registry import default_registry

    monkeypatch.syspath_prepend(str(setup["plugin"]))
    default_registry(refresh=True)
    yield
    monkeypatch.undo()
    default_registry(refresh=True)


def _spec(setup, behaviour: str):
    from towerkit.detect.spec import DetectorSpec

    return DetectorSpec(backend="faulty", mode="direct", settings={"behaviour": behaviour, "noise": "none"},
                        camera_settings={c: {"truth_csv": str(setup["truth"]), "camera_id": c} for c in CAMERAS})


def _run_video(setup, tmp_path, behaviour: str, **config):
    from towerkit.bundle import open_bundle
    from towerkit.runtime import RuntimeConfig, open_sink, run_video

    notes, rows = [], []
    out = tmp_path / "tracks.csv"
    summary = run_video(open_bundle(setup["bundle"]), setup["clips"], [open_sink(out, True)],
                        RuntimeConfig(detector=_spec(setup, behaviour), **config), notes.append, on_row=rows.append)
    return summary, rows, notes, out


@dataclass
class Result:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture()
def cli(capsys, monkeypatch):
    """`towerkit ARGS` in this process (the console entry point, its exit code and streams; no interpreter start)."""
    from towerkit.cli.main import main

    def call(*args: str) -> Result:
        capsys.readouterr()
        monkeypatch.setattr(sys, "argv", ["towerkit", *args])
        with pytest.raises(SystemExit) as info:
            main()
        out = capsys.readouterr()
        return Result(int(info.value.code or 0), out.out, out.err)

    return call


def _error_lines(result: Result) -> list[str]:
    return [line for line in result.stderr.splitlines() if line.startswith("error:")]


# 1. fault containment ------------------------------------------------------------------------------------------
def test_backend_raising_once_costs_one_frame_not_the_run(setup, tmp_path, faulty):
    summary, rows, notes, out = _run_video(setup, tmp_path, "raise_once")
    table = pd.read_csv(out)
    assert list(table["frame"]) == list(range(FRAMES)) and summary.frames == FRAMES
    assert summary.detector_failures == {"wsss-cam1": 1, "wsss-cam2": 1} and summary.dropped == {}
    assert table.loc[3, "n_cameras"] == 0 and (table.drop(index=3)["n_cameras"] == 2).all()
    assert not notes  # one failure is not a camera down


def test_backend_returning_garbage_ends_the_run_with_one_line_and_no_final_output(setup, tmp_path, faulty):
    from towerkit.errors import DetectorError

    with pytest.raises(DetectorError, match=r"every camera's detector failed by frame 2 \(wsss-cam1: backend "
                                            r"returned ndarray, not Detections; wsss-cam2: .*\)") as info:
        _run_video(setup, tmp_path, "garbage")
    assert "\n" not in str(info.value)
    assert not (tmp_path / "tracks.csv").exists()
    partial = pd.read_csv(tmp_path / "tracks.csv.partial")  # the two frame-sets before are kept, not renamed
    assert list(partial["frame"]) == [0, 1] and partial["lat_deg"].isna().all()


def test_invalid_boxes_are_discarded_and_counted(setup, tmp_path, faulty):
    clean, clean_rows, _, _ = _run_video(setup, tmp_path / "a", "none")
    summary, rows, _, _ = _run_video(setup, tmp_path / "b", "bad_boxes")
    assert summary.rejected_boxes == {"wsss-cam1": 2 * FRAMES, "wsss-cam2": 2 * FRAMES}
    assert [r.raw_lat_deg for r in rows] == [r.raw_lat_deg for r in clean_rows]  # the score-0.99 junk never chosen
    assert summary.located == clean.located == FRAMES


def test_hung_backend_is_abandoned_at_its_deadline_and_the_run_goes_on(setup, tmp_path, faulty):
    started = time.perf_counter()
    summary, rows, notes, out = _run_video(setup, tmp_path, "hang_once", detector_deadline_s=0.3)
    assert time.perf_counter() - started < 15.0
    assert summary.frames == FRAMES and summary.detector_failures == {"wsss-cam1": 1, "wsss-cam2": 1}
    assert [r.cameras for r in rows][3] == () and all(len(r.cameras) == 2 for r in rows[4:])
    assert (tmp_path / "tracks.csv").is_file()


def test_camera_down_after_k_failures_is_retried_with_backoff():
    from towerkit.runtime.guard import CameraHealth

    health = CameraHealth(max_failures=3, backoff_s=1.0, max_backoff_s=4.0)
    assert not health.failed(0.0, "x") and not health.failed(0.1, "x") and health.should_run(0.2)
    assert health.failed(0.2, "x") and health.down  # the third in a row
    assert not health.should_run(1.1) and health.should_run(1.2)
    health.failed(1.2, "x")  # the retry fails: twice the backoff
    assert health.next_backoff_s == 2.0 and not health.should_run(3.1) and health.should_run(3.2)
    health.failed(3.2, "x")
    health.failed(7.2, "x")
    assert health.next_backoff_s == 4.0  # capped
    assert health.succeeded() and not health.down and health.should_run(7.3)


def test_plugin_calling_sys_exit_at_import_is_an_ordinary_load_error(setup, tmp_path, faulty, cli):
    listed = cli("detectors", "list", "--check")
    assert listed.returncode == 0, listed.stderr
    assert "SystemExit: 3" in listed.stdout and "exiting" in listed.stdout
    out = tmp_path / "video.csv"
    run = cli("run", "--bundle", str(setup["bundle"]), "--video", f"wsss-cam1={setup['clips']['wsss-cam1']}",
              "--detector", "exiting", "--out", str(out))
    assert run.returncode == 2 and len(_error_lines(run)) == 1, run.stderr
    assert "detector 'exiting' cannot be used" in run.stderr and "SystemExit: 3" in run.stderr
    assert not out.exists() and not out.with_name("video.csv.partial").exists()


def test_sigterm_stops_a_run_whose_backend_is_in_a_busy_loop_within_a_second(setup, tmp_path):
    marker, out = tmp_path / "hanging", tmp_path / "tracks.csv"
    process = subprocess.Popen(
        [str(TOWERKIT), "run", "--bundle", str(setup["bundle"]), "--video", f"wsss-cam1={setup['clips']['wsss-cam1']}",
         "--video", f"wsss-cam2={setup['clips']['wsss-cam2']}", "--detector", "faulty", "--setting", "behaviour=hang",
         "--setting", f"marker={marker}", "--detector-deadline", "60", "--out", str(out)],
        cwd=REPO, stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(setup["plugin"])})
    try:
        ends = time.monotonic() + 60
        while not marker.exists() and process.poll() is None and time.monotonic() < ends:
            time.sleep(0.05)
        assert marker.exists(), process.stderr.read() if process.poll() is not None else "no hang"
        time.sleep(0.3)
        sent = time.monotonic()
        process.send_signal(signal.SIGTERM)
        code = process.wait(timeout=10)
        assert time.monotonic() - sent < 1.5  # a second, plus interpreter teardown on a busy machine
    finally:
        process.kill()
    assert code == 143, process.stderr.read()
    assert not out.exists()  # nothing was written: no output at all


def test_a_stream_that_cannot_be_opened_is_left_out_and_the_other_camera_runs(setup, tmp_path):
    from towerkit.bundle import open_bundle
    from towerkit.runtime import open_sink, run_video

    notes = []
    videos = {"wsss-cam1": setup["clips"]["wsss-cam1"], "wsss-cam2": "http://127.0.0.1:9/never.mjpg"}  # refused
    summary = run_video(open_bundle(setup["bundle"]), videos, [open_sink(tmp_path / "t.csv", True)],
                        notify=notes.append)
    assert summary.frames == FRAMES and any("camera wsss-cam2: video http://127.0.0.1:9" in n for n in notes)
    assert set(pd.read_csv(tmp_path / "t.csv")["cameras"].dropna()) == {"wsss-cam1"}


# 2. track management --------------------------------------------------------------------------------------------
def test_wild_first_estimate_costs_a_few_provisional_frames_not_seconds(setup, tmp_path):
    """The runtime's track stage (the bundle's sigma table, its runway frame) on an approach whose first estimate
    is 16.7 km off (a wild box on frame 0; the test bundle's random model cannot produce one from boxes, so the
    positions are given to the row builder as the positioner gives them), then 90 good ones at 70 m/s with metres of noise."""
    from towerkit.bundle import open_bundle
    from towerkit.positioning import RunwayPosition
    from towerkit.runtime import open_sink
    from towerkit.runtime.rows import RowBuilder
    from towerkit.runtime.tracking import TrackStage

    bundle = open_bundle(setup["bundle"])
    builder = RowBuilder(bundle, 1, TrackStage(bundle, notify=lambda m: None))
    rng = np.random.default_rng(0)
    sink = open_sink(tmp_path / "t.csv", True)
    rows = []
    for k in range(91):
        along, cross, up = -11_000.0 + 70.0 * k / 30.0, 0.0, 580.0 - 3.7 * k / 30.0
        along, cross, up = along + rng.normal(0, 5.0), cross + rng.normal(0, 1.0), up + rng.normal(0, 1.0)
        if k == 0:
            along -= 16_700.0
        position = RunwayPosition(along, cross, up, CAMERAS)
        row = builder.row(k, k / 30.0, position, builder.track.apply(k, k / 30.0, position))
        sink.write(row)
        rows.append(row)
    sink.close()
    truth_along = -11_000.0 + 70.0 * np.arange(91) / 30.0
    assert rows[0].provisional and rows[0].track == "init"
    assert [r.track for r in rows[1:4]] == ["rejected", "rejected", "restart"]  # M of N out of reach: rebuilt
    settled = rows[4:]
    assert not any(r.provisional for r in settled) and all(r.track == "tracking" for r in settled)
    assert max(abs(r.along_m - t) for r, t in zip(settled, truth_along[4:])) < 30.0  # on the aircraft
    written = pd.read_csv(tmp_path / "t.csv")
    assert written.loc[0, "provisional"] == 1 and (written.loc[4:, "provisional"] == 0).all()


# 3. one trust path ----------------------------------------------------------------------------------------------
def _bundle_copy(setup, tmp_path) -> Path:
    target = tmp_path / "copy.tkb"
    shutil.copytree(setup["bundle"], target)
    return target


def test_changed_mean_m_fails_verify_in_metres_and_run_refuses_it(setup, tmp_path, cli):
    from towerkit.bundle import verify_bundle

    copy = _bundle_copy(setup, tmp_path)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["output"]["mean_m"][0] += 900.0
    (copy / "manifest.json").write_text(json.dumps(manifest, indent=2))
    report = verify_bundle(copy)
    assert report.first_failure.name == "smoke inference"
    assert "positions differ from the stored expected_m by 900" in report.first_failure.detail
    out = tmp_path / "tracks.csv"
    result = cli("run", "--bundle", str(copy), "--detections", str(setup["boxes"]), "--out", str(out))
    assert result.returncode == 2 and len(_error_lines(result)) == 1, result.stderr
    assert "smoke inference: positions differ" in result.stderr and "not run" in result.stderr
    assert not out.exists() and not (tmp_path / "tracks.csv.partial").exists()


def test_swapped_calibration_models_are_refused_by_run(setup, tmp_path, registry):
    from towerkit.bundle import open_bundle
    from towerkit.bundle.verify import require_trusted
    from towerkit.errors import BundleError
    from towerkit.runtime import open_sink, run_video

    copy = _bundle_copy(setup, tmp_path)
    a, b = (copy / f"models/calibration-{c}.onnx" for c in CAMERAS)
    data_a, data_b = a.read_bytes(), b.read_bytes()
    a.write_bytes(data_b)
    b.write_bytes(data_a)
    manifest = json.loads((copy / "manifest.json").read_text())  # checksums made to match: only the models lie
    entries = {f["path"]: f for f in manifest["files"]}
    first, second = (entries[f"models/calibration-{c}.onnx"] for c in CAMERAS)
    first["sha256"], second["sha256"] = second["sha256"], first["sha256"]
    first["size_bytes"], second["size_bytes"] = second["size_bytes"], first["size_bytes"]
    (copy / "manifest.json").write_text(json.dumps(manifest, indent=2))
    bundle = open_bundle(copy)  # the files are intact ...
    with pytest.raises(BundleError, match="smoke inference"):
        require_trusted(bundle)  # ... the models are not
    out = tmp_path / "tracks.csv"
    with pytest.raises(BundleError, match="smoke inference"):
        run_video(bundle, setup["clips"], [open_sink(out, True)])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy.tkb"]


def test_estimates_outside_the_approach_volume_are_withheld_and_reported(setup, tmp_path):
    from towerkit.bundle import open_bundle
    from towerkit.runtime import RuntimeConfig, open_sink, run_detections
    from towerkit.runtime.volume import ApproachVolume

    notes = []
    config = RuntimeConfig(approach=ApproachVolume(along_min_m=-50.0, along_max_m=0.0), max_frames=20)
    summary = run_detections(open_bundle(setup["bundle"]), setup["boxes"], [open_sink(tmp_path / "t.csv", True)],
                             config, notes.append)
    assert summary.refused_positions == 20 and summary.located == 0
    assert any("estimate refused, outside the approach volume (along" in n for n in notes)
    assert pd.read_csv(tmp_path / "t.csv")["lat_deg"].isna().all()


# 4. input limits, 5. outputs, 8. exit 2 / byte-identical ------------------------------------------------------
def _csv(path: Path, lines: list[str]) -> Path:
    path.write_text("frame,t_s,camera_id,x_px,y_px,w_px,h_px,score\n" + "".join(f"{line}\n" for line in lines))
    return path


@pytest.mark.parametrize("lines, message", [
    (["0,0.0,wsss-cam1,960,540,20,7,0.9", "1e20,0.0333,wsss-cam1,960,540,20,7,0.9"], "frame 1e+20 is beyond the limit"),
    (["0,0.0,wsss-cam1,960,540,20,7,0.9", "2000000,66666.7,wsss-cam1,960,540,20,7,0.9"], "a gap of 66666.7 s"),
    (["0,0.0,,960,540,20,7,0.9"], "row 2: camera_id is empty"),
])
def test_rows_that_would_make_endless_or_huge_runs_exit_2_without_output(setup, tmp_path, lines, message, cli):
    out = tmp_path / "tracks.csv"
    result = cli("run", "--bundle", str(setup["bundle"]), "--detections", str(_csv(tmp_path / "b.csv", lines)),
                 "--out", str(out))
    assert result.returncode == 2 and len(_error_lines(result)) == 1 and message in result.stderr, result.stderr
    assert not out.exists() and not (tmp_path / "tracks.csv.partial").exists()


def test_output_equal_to_an_input_or_already_being_written_is_refused(setup, tmp_path, cli):
    boxes = tmp_path / "boxes.csv"
    shutil.copy(setup["boxes"], boxes)
    before = boxes.read_bytes()
    result = cli("run", "--bundle", str(setup["bundle"]), "--detections", str(boxes), "--out", str(boxes))
    assert result.returncode == 2 and "--out" in result.stderr and "is the same file as --detections" in result.stderr
    clip = tmp_path / "cam1.mp4"
    shutil.copy(setup["clips"]["wsss-cam1"], clip)
    result = cli("run", "--bundle", str(setup["bundle"]), "--video", f"wsss-cam1={clip}", "--out",
                 str(tmp_path / "t.csv"), "--annotate", str(clip))
    assert result.returncode == 2 and "--annotate" in result.stderr and "--video wsss-cam1" in result.stderr
    assert boxes.read_bytes() == before and clip.read_bytes() == setup["clips"]["wsss-cam1"].read_bytes()
    (tmp_path / "t.csv.partial").write_text("frame\n0\n")  # another run is writing t.csv (or was interrupted)
    result = cli("run", "--bundle", str(setup["bundle"]), "--detections", str(boxes), "--out", str(tmp_path / "t.csv"))
    assert result.returncode == 2 and "t.csv.partial exists" in result.stderr and len(_error_lines(result)) == 1
    assert (tmp_path / "t.csv.partial").read_text() == "frame\n0\n" and not (tmp_path / "t.csv").exists()


@pytest.mark.parametrize("args, message", [(["--threads", "0"], "--threads: Input should be greater than or equal to 1"),
                                           (["--mode", "bogus"], "--mode: Input should be")])
def test_bad_option_values_exit_2_with_one_line(setup, tmp_path, args, message, cli):
    result = cli("run", "--bundle", str(setup["bundle"]), "--detections", str(setup["boxes"]), "--out",
                 str(tmp_path / "t.csv"), *args)
    assert result.returncode == 2 and len(_error_lines(result)) == 1 and message in result.stderr, result.stderr


def test_no_latency_outputs_are_byte_identical(setup, tmp_path, cli):
    outputs = []
    for name in ("a.csv", "b.csv", "c.csv"):
        extra = [] if name == "c.csv" else ["--no-latency"]
        result = cli("run", "--bundle", str(setup["bundle"]), "--detections", str(setup["boxes"]), "--out",
                     str(tmp_path / name), "--max-frames", "60", *extra)
        assert result.returncode == 0, result.stderr
        outputs.append((tmp_path / name).read_bytes())
    assert outputs[0] == outputs[1] and b"latency_ms" not in outputs[0]
    assert b"latency_ms" in outputs[2]


def test_sigint_mid_run_keeps_complete_rows_in_partial_and_never_the_final_name(setup, tmp_path):
    table = pd.read_csv(setup["boxes"])
    long_parts = [table.assign(frame=table["frame"] + k * 400, t_s=(table["frame"] + k * 400) / 30.0)
                  for k in range(40)]  # 16,000 frame-sets: far longer than the test waits
    long_csv = tmp_path / "long.csv"
    pd.concat(long_parts).to_csv(long_csv, index=False)
    out = tmp_path / "tracks.csv"
    # A shell without job control starts background commands with SIGINT ignored, and an ignored signal is
    # inherited through exec: a suite launched with `... &` would hand the run an immune SIGINT. The run gets
    # Python's default handler here, as an interactive terminal gives it.
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        process = subprocess.Popen([str(TOWERKIT), "run", "--bundle", str(setup["bundle"]), "--detections",
                                    str(long_csv), "--out", str(out)], cwd=REPO, stderr=subprocess.PIPE, text=True)
    finally:
        signal.signal(signal.SIGINT, inherited)
    partial = tmp_path / "tracks.csv.partial"
    try:
        ends = time.monotonic() + 60
        while process.poll() is None and time.monotonic() < ends:
            if partial.exists() and partial.stat().st_size > 20_000:
                break
            time.sleep(0.05)
        sent = time.monotonic()
        process.send_signal(signal.SIGINT)
        code = process.wait(timeout=10)
        assert time.monotonic() - sent < 1.5
    finally:
        process.kill()
    stderr = process.stderr.read()
    assert code == 130, stderr
    assert not out.exists()
    kept = pd.read_csv(partial)
    assert 0 < len(kept) < 16_000 and list(kept["frame"]) == list(range(len(kept)))
    assert partial.read_text().endswith("\n")  # every row whole
    assert "run stopped after" in stderr and "(interrupted)" in stderr and "the final name was not written" in stderr


# 7. descriptors ---------------------------------------------------------------------------------------------------
def test_duplicate_yaml_key_is_an_error_in_files_and_in_bundles(descriptor_tree, tmp_path, cli):
    from towerkit.bundle.load import parse_descriptor
    from towerkit.descriptors import Camera
    from towerkit.errors import BundleError

    path = descriptor_tree / "cameras" / "WSSS" / "wsss-cam1.yaml"
    text = path.read_text()
    doubled = text.replace("fx_px: 5000.0,", "fx_px: 5000.0, fx_px: 100.0,", 1)
    assert doubled != text
    path.write_text(doubled)
    result = cli("camera", "validate", str(path), "--root", str(descriptor_tree))
    assert result.returncode == 2 and "duplicate key 'fx_px' (first at line" in result.stderr, result.stderr
    assert len(_error_lines(result)) == 1
    with pytest.raises(BundleError, match="duplicate key 'fx_px'"):
        parse_descriptor(doubled.encode(), Camera, "cameras/wsss-cam1.yaml")


@pytest.mark.parametrize("edit, message", [
    (("width_px: 1920", "width_px: true"), "width_px: Input should be a valid integer"),
    (("fx_px: 5000.0", "fx_px: 1.0e-300"), "field of view"),
    (("lat_deg: 1.355", "lat_deg: -45.0"), "km from WSSS's nearest runway threshold"),
    (("[0.0, 0.0, 0.0, 0.0, 0.0]", "[40.0, 0.0, 0.0, 0.0, 0.0]"), "distortion k1 = 40 is beyond"),
])
def test_implausible_descriptors_are_refused(descriptor_tree, edit, message):
    from towerkit.descriptors import Registry
    from towerkit.errors import DescriptorError

    path = descriptor_tree / "cameras" / "WSSS" / "wsss-cam1.yaml"
    text = path.read_text()
    assert edit[0] in text, edit
    path.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(DescriptorError, match=message):
        Registry.from_root(descriptor_tree)


def test_descriptor_over_the_size_cap_is_refused_unread(tmp_path):
    from towerkit.descriptors.loading import MAX_DESCRIPTOR_BYTES, load_camera
    from towerkit.errors import DescriptorError

    big = tmp_path / "big.yaml"
    big.write_text("id: x\n" + "#" * (MAX_DESCRIPTOR_BYTES + 10) + "\n")
    with pytest.raises(DescriptorError, match="a descriptor is at most"):
        load_camera(big)
