"""towerkit.files, the one atomic writer: mode from the umask for every kind, a failed write keeps the old file and
leaves no temporary, a reader never sees a half-written file; and the writers built on it (bundles, history)."""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from towerkit import files
from towerkit.bundle.archive import read_bundle_files, write_bundle
from towerkit.train.history import read_history, write_history

IMAGE = np.random.default_rng(0).integers(0, 255, (24, 32, 3), dtype=np.uint8)
TABLE = pd.DataFrame({"frame": [0, 1], "camera_id": ["c1", "c2"], "x_px": [1.23456789, np.nan]})

WRITERS: dict[str, Callable[[Path], Path]] = {
    "bytes": lambda p: files.write_bytes_atomic(p, b"\x00new"),
    "text": lambda p: files.write_text_atomic(p, "new\n"),
    "json": lambda p: files.write_json_atomic(p, {"b": 1, "a": [1.5]}),
    "csv": lambda p: files.write_csv_atomic(p, TABLE, "%.3f"),
    "png": lambda p: files.write_png_atomic(p, IMAGE),
    "zip bundle": lambda p: write_bundle({"manifest.json": b"{}", "m/model.onnx": b"x"}, p, as_zip=True, overwrite=True),
    "history": lambda p: write_history(p, [{"phase": "a", "epoch": 0, "head": "h", "train_loss": 1.0}]) or p,
}


@pytest.fixture()
def umask_022() -> Iterator[None]:
    old = os.umask(0o022)
    try:
        yield
    finally:
        os.umask(old)


def _entries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


@pytest.mark.parametrize("kind", sorted(WRITERS))
def test_every_writer_kind_gets_0644_under_umask_022(tmp_path, umask_022, kind):
    path = WRITERS[kind](tmp_path / "sub" / "out")
    assert path.stat().st_mode & 0o777 == 0o644
    assert _entries(tmp_path / "sub") == ["out"]  # no temporary left


def test_the_mode_follows_the_umask_not_a_fixed_value(tmp_path):
    old = os.umask(0o077)
    try:
        path = files.write_text_atomic(tmp_path / "private.txt", "x")
        bundle = write_bundle({"manifest.json": b"{}", "m/a.onnx": b"x"}, tmp_path / "bundle", as_zip=False)
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o600
    assert bundle.stat().st_mode & 0o777 == 0o700 and (bundle / "m" / "a.onnx").stat().st_mode & 0o777 == 0o600


def test_directory_bundle_modes_under_umask_022(tmp_path, umask_022):
    out = write_bundle({"manifest.json": b"{}", "m/a.onnx": b"x"}, tmp_path / "bundle", as_zip=False)
    assert out.stat().st_mode & 0o777 == 0o755 and (out / "m").stat().st_mode & 0o777 == 0o755
    assert (out / "m" / "a.onnx").stat().st_mode & 0o777 == 0o644


def test_contents_are_what_each_kind_promises(tmp_path):
    import cv2

    assert files.write_text_atomic(tmp_path / "t", "a\nb\n").read_bytes() == b"a\nb\n"
    assert json.loads(files.write_json_atomic(tmp_path / "j", {"b": 1, "a": 2}).read_text()) == {"a": 2, "b": 1}
    assert (tmp_path / "j").read_text() == '{\n  "a": 2,\n  "b": 1\n}\n'
    assert files.write_csv_atomic(tmp_path / "c.csv", TABLE, "%.3f").read_text() == "frame,camera_id,x_px\n0,c1,1.235\n1,c2,\n"
    png = files.write_png_atomic(tmp_path / "i.png", IMAGE)
    np.testing.assert_array_equal(cv2.imread(str(png)), IMAGE)
    assert cv2.imwrite(str(tmp_path / "direct.png"), IMAGE, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    assert png.read_bytes() == (tmp_path / "direct.png").read_bytes()  # the same bytes as cv2.imwrite wrote before


@pytest.mark.parametrize("kind", sorted(WRITERS))
def test_a_failure_mid_write_keeps_the_previous_file_and_leaves_no_temporary(tmp_path, monkeypatch, kind):
    path = tmp_path / "out"
    path.write_bytes(b"previous")

    def broken_fsync(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", broken_fsync)  # the bytes went to the temporary; committing them fails
    with pytest.raises(OSError, match="No space left"):
        WRITERS[kind](path)
    assert path.read_bytes() == b"previous"
    assert _entries(tmp_path) == ["out"]


def test_a_failing_rename_keeps_the_previous_file(tmp_path, monkeypatch):
    path = files.write_text_atomic(tmp_path / "report.md", "old")

    def broken_replace(src: object, dst: object) -> None:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(files.os, "replace", broken_replace)
    with pytest.raises(PermissionError):
        files.write_text_atomic(path, "new")
    assert path.read_text() == "old" and _entries(tmp_path) == ["report.md"]


def test_a_failing_directory_swap_puts_the_old_bundle_back(tmp_path, monkeypatch):
    out = write_bundle({"manifest.json": b"old", "m/a.onnx": b"1"}, tmp_path / "bundle", as_zip=False)
    real_replace = os.replace
    calls = []

    def replace_failing_second(src: object, dst: object) -> None:
        calls.append((src, dst))
        if len(calls) == 2:  # old moved aside, then the new directory's rename fails
            raise OSError(5, "Input/output error")
        real_replace(src, dst)

    monkeypatch.setattr(files.os, "replace", replace_failing_second)
    with pytest.raises(OSError, match="Input/output"):
        write_bundle({"manifest.json": b"new"}, out, as_zip=False, overwrite=True)
    assert read_bundle_files(out).files == {"manifest.json": b"old", "m/a.onnx": b"1"}
    assert _entries(tmp_path) == ["bundle"]


def test_readers_see_the_old_file_until_the_new_one_is_complete(tmp_path):
    path = files.write_text_atomic(tmp_path / "tracks.csv", "old,file\n")
    with files.atomic_file(path) as handle:
        handle.write(b"new,fi")
        handle.flush()
        assert path.read_text() == "old,file\n"  # half written: readers still get the whole old file
        handle.write(b"le\n")
        assert path.read_text() == "old,file\n"
    assert path.read_text() == "new,file\n" and _entries(tmp_path) == ["tracks.csv"]
    with pytest.raises(RuntimeError), files.atomic_file(path) as handle:
        handle.write(b"partial")
        raise RuntimeError("producer crashed")
    assert path.read_text() == "new,file\n" and _entries(tmp_path) == ["tracks.csv"]


def test_bundles_replace_one_another_whatever_their_kind(tmp_path):
    out = tmp_path / "bundle"
    write_bundle({"manifest.json": b"dir"}, out, as_zip=False)
    write_bundle({"manifest.json": b"zip"}, out, as_zip=True, overwrite=True)
    assert out.is_file() and read_bundle_files(out).files == {"manifest.json": b"zip"}
    write_bundle({"manifest.json": b"dir again"}, out, as_zip=False, overwrite=True)
    assert out.is_dir() and read_bundle_files(out).files == {"manifest.json": b"dir again"}
    assert _entries(tmp_path) == ["bundle"]


def test_history_round_trips_through_the_atomic_csv(tmp_path):
    write_history(tmp_path / "run" / "history.csv", [{"phase": "p", "epoch": 1, "head": "lstm", "lr": 1e-3, "train_loss": 0.5}])
    table = read_history(tmp_path / "run" / "history.csv")
    assert table.loc[0, "train_loss"] == 0.5 and list(table.columns[:3]) == ["phase", "epoch", "head"]
