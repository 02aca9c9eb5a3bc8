"""Atomic file writes: the one way towerkit puts a finished file (or bundle directory) on disk.

A file is written to a new temporary name in the target's own folder, flushed and fsynced, renamed over the target
(os.replace: atomic on POSIX and Windows), and the folder is fsynced where the platform allows it. A reader sees the
old file or the new one, never half of one; a failure at any point leaves the old file as it was and no temporary
behind. The temporary is created with mode 0o666 and the kernel applies the umask, so the file comes out
0o666 & ~umask (0o644 under umask 022) like any file a program creates, not tempfile.mkstemp's private 0o600.

Bytes, text (UTF-8, newlines as given), JSON, CSV (anything with pandas' `to_csv`) and PNG (cv2.imencode).
Streaming writers (the runtime's sinks, video encoders) keep their own partial files.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from towerkit.errors import DataError

_FILE_MODE = 0o666  # before the umask
_DIRECTORY_MODE = 0o777


def _temporary_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")


def fsync_directory(folder: Path) -> None:
    """Make a rename in `folder` durable; a no-op where directories cannot be opened (Windows)."""
    flags = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0)
    try:
        fd = os.open(folder, flags)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems refuse fsync on a directory; the rename itself is still atomic
    finally:
        os.close(fd)


@contextmanager
def atomic_file(path: Path | str) -> Iterator[IO[bytes]]:
    """A binary handle on a temporary beside `path`; on a clean exit it is fsynced and renamed onto `path`.

    For writers that stream (a zip archive); everything else uses the write_* functions below.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = _temporary_name(path)
    fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), _FILE_MODE)
    try:
        with os.fdopen(fd, "wb") as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        _swap_into_place(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def write_bytes_atomic(path: Path | str, data: bytes) -> Path:
    """Write `data` to `path` atomically (module docstring); returns the path."""
    with atomic_file(path) as handle:
        handle.write(data)
    return Path(path)


def write_text_atomic(path: Path | str, text: str) -> Path:
    """UTF-8 text, newlines written exactly as given ('\\n' stays '\\n' on every platform)."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: Path | str, data: Any, *, sort_keys: bool = True) -> Path:
    """Indented JSON plus a final newline; sorted keys give the same bytes for the same data."""
    return write_text_atomic(path, json.dumps(data, indent=2, sort_keys=sort_keys) + "\n")


def write_csv_atomic(path: Path | str, table: Any, float_format: str | None = None) -> Path:
    """A pandas DataFrame as CSV without its index, floats through `float_format` (e.g. "%.4f"; None: pandas' repr),
    '\\n' line ends."""
    return write_text_atomic(path, table.to_csv(index=False, float_format=float_format, lineterminator="\n"))


def write_png_atomic(path: Path | str, image_bgr: Any, compression: int = 9) -> Path:
    """A BGR (or grey) uint8 image as PNG, encoded in memory by OpenCV (compression 0-9), then written atomically."""
    import cv2

    ok, encoded = cv2.imencode(".png", image_bgr, [cv2.IMWRITE_PNG_COMPRESSION, int(compression)])
    if not ok:
        raise DataError(f"{path}: OpenCV could not encode the image as PNG")
    return write_bytes_atomic(path, encoded.tobytes())


def write_directory_atomic(path: Path | str, files: Mapping[str, bytes]) -> Path:
    """A directory of files (relative names -> bytes), built and fsynced beside `path`, then renamed into place.

    Names must be checked by the caller (no '..', no absolute paths). Directories get 0o777 & ~umask, files
    0o666 & ~umask.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = _temporary_name(path)
    os.mkdir(temporary, _DIRECTORY_MODE)
    try:
        for name, data in files.items():
            target = temporary / name
            target.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), _FILE_MODE)
            with os.fdopen(fd, "wb") as handle:
                handle.write(data)
                handle.flush()
                os.fsync(handle.fileno())
        _swap_into_place(temporary, path)
    except BaseException:
        shutil.rmtree(temporary, ignore_errors=True)
        raise
    return path


def _swap_into_place(temporary: Path, path: Path) -> None:
    """Rename `temporary` onto `path`. A file replaces a file in one os.replace; where a directory is involved
    (os.replace cannot put a directory over anything, nor a file over a directory) whatever is at `path` is moved
    aside first, moved back if the rename fails, and removed once the new one is in place."""
    old = None
    if (temporary.is_dir() or (path.is_dir() and not path.is_symlink())) and (path.exists() or path.is_symlink()):
        old = path.with_name(f".{path.name}.old-{secrets.token_hex(6)}")
        os.replace(path, old)
    try:
        os.replace(temporary, path)
    except BaseException:
        if old is not None:
            os.replace(old, path)
        raise
    fsync_directory(path.parent)
    if old is not None:
        shutil.rmtree(old) if old.is_dir() and not old.is_symlink() else old.unlink()
