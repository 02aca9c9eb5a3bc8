"""Live feeds from a site file (issue 14 item 6): `${ENV}` expansion with the credentials kept out of argv and of
every message, a real reconnecting feed (OpenCV reading a video file that disappears and comes back), and each
camera's status in the rows and on stderr."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import pandas as pd
import pytest

from benchmarks.untrained_bundle import approach_boxes, make_run, write_clip

pytest.importorskip("torch")

from towerkit.bundle import open_bundle  # noqa: E402
from towerkit.export import build_bundle  # noqa: E402
from towerkit.errors import DataError  # noqa: E402
from towerkit.runtime import RuntimeConfig, open_sink  # noqa: E402
from towerkit.runtime.site import load_site, redact, run_site  # noqa: E402

TOWERKIT = Path(sys.executable).with_name("towerkit")
SECRET = "pa55-w0rd-xyz"


@pytest.fixture(scope="module")
def setup(tmp_path_factory, registry) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("site")
    bundle = build_bundle(make_run(root / "run", registry), root / "b.tkb").path
    clips = {}
    for camera_id, frames in (("wsss-cam1", 80), ("wsss-cam2", 15)):
        boxes = approach_boxes(registry, camera_id, frames, start_nm=3.0)
        clips[camera_id] = write_clip(root / f"{camera_id}.mp4", boxes[:, :2], boxes[:, 2])
    return {"root": root, "bundle": bundle, **clips}


def test_site_file_expands_the_environment_and_shows_only_redacted_addresses(tmp_path: Path):
    site = tmp_path / "site.yaml"
    site.write_text("cameras:\n  wsss-cam1: rtsp://${CAM_USER}:${CAM_PASSWORD}@10.20.0.11:554/s1\n"
                    "  wsss-cam2: recordings/cam2.mp4\n  wsss-cam3: https://cam3.example/live?token=${CAM3_TOKEN}&x=1\n"
                    "reconnect:\n  initial_s: 0.25\n")
    loaded = load_site(site, {"CAM_USER": "tower", "CAM_PASSWORD": SECRET, "CAM3_TOKEN": "t0ken-abc"})
    feeds = {f.camera_id: f for f in loaded.feeds}
    assert feeds["wsss-cam1"].url == f"rtsp://tower:{SECRET}@10.20.0.11:554/s1"
    assert feeds["wsss-cam1"].display == "rtsp://***@10.20.0.11:554/s1"
    assert feeds["wsss-cam2"].url == str((tmp_path / "recordings/cam2.mp4").resolve())  # relative to the site file
    assert feeds["wsss-cam3"].display == "https://cam3.example/live?token=***&x=1"
    assert SECRET not in repr(loaded.feeds) and loaded.content.reconnect.initial_s == 0.25
    message = f"OpenCV: cannot open {feeds['wsss-cam1'].url}; also {SECRET} and t0ken-abc"
    scrubbed = loaded.scrub(message)
    assert SECRET not in scrubbed and "t0ken-abc" not in scrubbed and "rtsp://***@10.20.0.11:554/s1" in scrubbed
    assert redact("http://u:p@h/x?password=abc&k=2") == "http://***@h/x?password=***&k=2"


def test_site_file_errors_are_one_line_without_secrets(tmp_path: Path):
    site = tmp_path / "site.yaml"
    site.write_text("cameras:\n  wsss-cam1: rtsp://u:${CAM_PASSWORD}@h/s\n")
    with pytest.raises(DataError, match=r"cameras.wsss-cam1: environment variable CAM_PASSWORD is not set"):
        load_site(site, {})
    site.write_text("cameras:\n  wsss-cam1: rtsp://user:literal-secret@h/s\nreconect: {}\n")
    with pytest.raises(DataError) as error:
        load_site(site, {})
    assert "reconect" in str(error.value) and "literal-secret" not in str(error.value)
    site.write_text("cameras: {}\n")
    with pytest.raises(DataError, match="cameras"):
        load_site(site, {})


def test_a_feed_that_disappears_reconnects_and_the_others_go_on(setup, tmp_path: Path):
    """wsss-cam2's recording is moved away while it plays: at its end the feed is lost, reopening fails (backoff),
    the run goes on with wsss-cam1; the file comes back and wsss-cam2 reconnects. Real OpenCV on real files."""
    cam2 = setup["wsss-cam2"]
    hidden = tmp_path / "away.mp4"
    site = tmp_path / "site.yaml"
    site.write_text(f"cameras:\n  wsss-cam1: {setup['wsss-cam1']}\n  wsss-cam2: ${{CAM2}}\n"
                    "reconnect: {initial_s: 0.05, max_s: 0.2}\n")
    os.environ["CAM2"] = str(cam2)
    try:
        loaded = load_site(site)
    finally:
        del os.environ["CAM2"]
    bundle = open_bundle(setup["bundle"])
    messages: list[str] = []
    rows = []

    def on_row(row) -> None:
        rows.append(row)
        if len(rows) == 2:
            cam2.rename(hidden)  # gone while its reader still plays the open file
        if len(rows) == 40:
            assert "wsss-cam2=reconnecting" in row.camera_status
            hidden.rename(cam2)  # back: the next attempt reconnects
            time.sleep(0.5)  # longer than the backoff's 0.2 s cap: the retry lands before the 60th frame-set however
            # fast the run is (the feeds are files, read as fast as the detectors go)

    started = datetime.now(timezone.utc)
    summary = run_site(bundle, loaded, [open_sink(tmp_path / "t.csv", False)], RuntimeConfig(max_frames=60),
                       messages.append, on_row=on_row)
    assert summary.frames == 60 and summary.dropped == {}
    status = [dict(item.split("=") for item in r.camera_status.split(";"))["wsss-cam2"] for r in rows]
    first_loss = status.index("reconnecting")
    back = status.index("connected", first_loss)
    assert status[:first_loss] == ["connected"] * first_loss and 10 <= first_loss <= 20  # its 15 frames, then lost
    assert back > 40 - 1 and all(s == "reconnecting" for s in status[first_loss:40])
    for row in rows[first_loss:40]:  # the run went on without it
        assert "wsss-cam2" not in row.cameras and row.camera_status.startswith("wsss-cam1=connected")
    assert any("wsss-cam2" in r.cameras for r in rows[back:])  # and uses it again
    said = "\n".join(messages)
    assert "camera wsss-cam2: reconnecting" in said and "camera wsss-cam2: connected" in said
    assert "cannot be opened; next try in" in said
    out = pd.read_csv(tmp_path / "t.csv")
    assert len(out) == 60 and list(out.camera_status) == [r.camera_status for r in rows]
    stamps = [datetime.fromisoformat(t.replace("Z", "+00:00")) for t in out.time_utc]  # live: the wall clock
    assert stamps == sorted(stamps) and started.replace(microsecond=0) <= stamps[0]
    assert stamps[-1] <= datetime.now(timezone.utc)


def test_cli_site_run_never_prints_the_credentials(setup, tmp_path: Path):
    """The real entry point with a site file whose second camera is a refused stream with a password: the
    password is in the environment only, never in argv, stderr, stdout or the output; the camera is given up."""
    site = tmp_path / "site.yaml"
    site.write_text(f"cameras:\n  wsss-cam1: {setup['wsss-cam1']}\n"
                    "  wsss-cam2: rtsp://tower:${TK_CAM_PASSWORD}@127.0.0.1:9/live\n"
                    "reconnect: {initial_s: 0.05, max_s: 0.1, give_up_s: 0.5, open_timeout_s: 1}\n")
    out = tmp_path / "tracks.csv"
    env = {**os.environ, "TK_CAM_PASSWORD": SECRET, "COLUMNS": "200"}
    started = time.perf_counter()
    result = subprocess.run([str(TOWERKIT), "run", "--bundle", str(setup["bundle"]), "--site", str(site), "--out",
                             str(out), "--max-frames", "30"], capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr
    assert time.perf_counter() - started < 60
    text = result.stdout + result.stderr + out.read_text()
    assert SECRET not in text
    assert "rtsp://***@127.0.0.1:9/live" in result.stderr and "camera wsss-cam2: reconnecting" in result.stderr
    table = pd.read_csv(out)
    assert len(table) == 30 and table.camera_status.str.startswith("wsss-cam1=connected").all()
    missing = subprocess.run([str(TOWERKIT), "run", "--bundle", str(setup["bundle"]), "--site", str(site), "--out",
                              str(tmp_path / "x.csv")], capture_output=True, text=True, timeout=120,
                             env={k: v for k, v in env.items() if k != "TK_CAM_PASSWORD"})
    assert missing.returncode == 2 and "TK_CAM_PASSWORD is not set" in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1 and not (tmp_path / "x.csv").exists()


def test_a_live_feed_that_stalls_is_kept_marked_stalled_and_comes_back(setup, tmp_path: Path):
    """wsss-cam2's stream (its real clip through OpenCV) stops sending after 5 frames: after the stall timeout it
    is `stalled`, kept and not waited for (the run goes on with wsss-cam1 at full speed); frames resume and it is
    `connected` again."""
    import threading

    import cv2

    from towerkit.runtime import run_sources
    from towerkit.runtime.reconnect import ReconnectConfig, ReconnectingSource

    resume = threading.Event()

    class StallingStream:
        def __init__(self, path: Path) -> None:
            self.capture, self.reads = cv2.VideoCapture(str(path)), 0

        def read(self):
            self.reads += 1
            if self.reads == 6:
                resume.wait(20)  # the network hangs
            return self.capture.read()

        def release(self) -> None:
            self.capture.release()

    config = ReconnectConfig(initial_s=0.05, max_s=0.1)
    messages: list[str] = []
    sources = {
        "wsss-cam1": ReconnectingSource("wsss-cam1", str(setup["wsss-cam1"]), "cam1.mp4", config, messages.append),
        "wsss-cam2": ReconnectingSource("wsss-cam2", "unused", "cam2-stream", config, messages.append,
                                        opener=lambda url, cfg: StallingStream(setup["wsss-cam2"])),
    }
    rows = []

    def on_row(row) -> None:
        rows.append(row)
        if len(rows) == 25:
            resume.set()

    started = time.perf_counter()
    summary = run_sources(open_bundle(setup["bundle"]), sources, [open_sink(tmp_path / "t.csv", False)],
                          RuntimeConfig(max_frames=40, stall_timeout_s=0.3), messages.append, on_row=on_row)
    resume.set()
    assert summary.frames == 40 and summary.dropped == {}
    status = [dict(item.split("=") for item in r.camera_status.split(";"))["wsss-cam2"] for r in rows]
    stalled = status.index("stalled")
    assert status[:stalled] == ["connected"] * stalled and stalled <= 6
    assert set(status[stalled:25]) == {"stalled"} and "connected" in status[25:]
    assert all("wsss-cam2" not in r.cameras for r in rows[stalled:25])
    assert time.perf_counter() - started < 15  # one stall timeout, not one per frame-set
    assert "camera wsss-cam2: stalled (no frame for 0.3 s)" in messages
