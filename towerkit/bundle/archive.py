"""Reading and writing bundle containers (a directory, or a zip archive) with the path checks of docs/CONVENTIONS.md section 7.

Nothing is ever extracted: a zip is read member by member into memory (ONNX sessions are built from bytes), so an
archive cannot write outside anywhere. Every member name is still checked, because a bundle that carries a
`../` entry, an absolute path or a symlink was made to attack whoever unpacks it, and it is refused outright.
Directory bundles may not contain symlinks either (a link could point a checksummed name at any file).
"""

from __future__ import annotations

import json
import os
import stat
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from towerkit.bundle.manifest import MANIFEST_FILE, unsafe_path_reason
from towerkit.errors import BundleError
from towerkit.files import atomic_file, write_directory_atomic

#: Refuse bundles that hold or claim to unpack to more than this (a zip bomb guard; real bundles are a few MB,
#: the paper-sized model's under 10 MB).
MAX_TOTAL_BYTES = 256 * 1024**2
#: manifest.json is read before any other member; a larger one is not a manifest.
MAX_MANIFEST_BYTES = 16 * 1024**2


@dataclass(frozen=True)
class BundleFiles:
    """The files of a bundle as bytes by relative POSIX path (`kind` is "directory" or "zip")."""

    location: Path
    kind: str
    files: Mapping[str, bytes] = field(repr=False)

    def read(self, path: str) -> bytes:
        try:
            return self.files[path]
        except KeyError:
            raise BundleError(f"{self.location}: missing file {path!r} (listed in {MANIFEST_FILE})") from None


def read_bundle_files(location: Path | str) -> BundleFiles:
    """All files of the bundle at `location` (a directory or a .zip), after the safety checks."""
    location = Path(location)
    if location.is_symlink():
        raise BundleError(f"{location}: is a symlink; pass the bundle itself")
    if location.is_dir():
        return BundleFiles(location, "directory", _read_directory(location))
    if location.is_file():
        if not zipfile.is_zipfile(location):
            raise BundleError(f"{location}: neither a bundle directory nor a zip archive")
        return BundleFiles(location, "zip", _read_zip(location))
    raise BundleError(f"{location}: no such bundle (build one with `towerkit bundle build`)")


def _read_directory(root: Path) -> dict[str, bytes]:
    files: dict[str, bytes] = {}
    total = 0
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        for name in sorted(dirnames + filenames):
            full = Path(dirpath) / name
            relative = full.relative_to(root).as_posix()
            mode = os.lstat(full).st_mode
            if stat.S_ISLNK(mode):
                raise BundleError(f"{root}: {relative} is a symlink; bundles may not contain links")
            if stat.S_ISDIR(mode):
                continue
            if not stat.S_ISREG(mode):
                raise BundleError(f"{root}: {relative} is not a regular file")
            problem = unsafe_path_reason(relative)
            if problem:
                raise BundleError(f"{root}: {problem}")
            total += os.lstat(full).st_size
            if total > MAX_TOTAL_BYTES:
                raise BundleError(f"{root}: holds more than {MAX_TOTAL_BYTES} bytes; not a towerkit bundle")
            files[relative] = full.read_bytes()
    return files


def _read_zip(path: Path) -> dict[str, bytes]:
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise BundleError(f"{path}: not a readable zip archive ({exc})") from None
    with archive:
        members = archive.infolist()
        seen: set[str] = set()
        for info in members:  # check every name before reading any content
            name = info.filename
            problem = unsafe_path_reason(name.removesuffix("/") if info.is_dir() else name)
            if problem:
                raise BundleError(f"{path}: refused archive entry {name!r}: {problem}")
            mode = info.external_attr >> 16
            if stat.S_ISLNK(mode):
                raise BundleError(f"{path}: refused archive entry {name!r}: symlinks are not allowed in bundles")
            if name in seen:
                raise BundleError(f"{path}: archive entry {name!r} appears twice")
            seen.add(name)
        if sum(i.file_size for i in members) > MAX_TOTAL_BYTES:
            raise BundleError(f"{path}: unpacks to more than {MAX_TOTAL_BYTES} bytes; not a towerkit bundle")
        files: dict[str, bytes] = {}
        by_name = {info.filename: info for info in members if not info.is_dir()}
        manifest = by_name.get(MANIFEST_FILE)
        if manifest is not None:
            files[MANIFEST_FILE] = _member(archive, path, manifest, MAX_MANIFEST_BYTES)
            listed = _listed_sizes(files[MANIFEST_FILE])
            for name, info in by_name.items():  # refused before any of them is decompressed
                if name == MANIFEST_FILE:
                    continue
                if listed is not None and name not in listed:
                    raise BundleError(f"{path}: file {name!r} is not listed in {MANIFEST_FILE} (added after the build?)")
                if listed is not None and info.file_size != listed[name]:
                    raise BundleError(f"{path}: archive entry {name!r} claims {info.file_size} bytes; {MANIFEST_FILE} "
                                      f"records {listed[name]}")
        for name, info in by_name.items():
            if name not in files:
                files[name] = _member(archive, path, info, info.file_size)
    return files


def _member(archive: zipfile.ZipFile, path: Path, info: zipfile.ZipInfo, limit: int) -> bytes:
    """One member's bytes, never decompressing more than `limit` (+1 to notice a header that lies)."""
    if info.file_size > limit:
        raise BundleError(f"{path}: archive entry {info.filename!r} is {info.file_size} bytes (at most {limit})")
    try:
        with archive.open(info) as handle:
            data = handle.read(limit + 1)
    except (zipfile.BadZipFile, OSError, ValueError) as exc:  # CRC errors, truncated members
        raise BundleError(f"{path}: archive entry {info.filename!r} is corrupt ({exc})") from None
    if len(data) > limit:
        raise BundleError(f"{path}: archive entry {info.filename!r} unpacks to more than its header says")
    return data


def _listed_sizes(manifest: bytes) -> dict[str, int] | None:
    """path -> size_bytes of the manifest's file list, or None when it cannot be read (open_bundle then says why)."""
    try:
        files = json.loads(manifest.decode("utf-8")).get("files")
        return {str(f["path"]): int(f["size_bytes"]) for f in files}
    except (UnicodeDecodeError, ValueError, TypeError, KeyError, AttributeError):
        return None


# writing -------------------------------------------------------------------------------------------------
def write_bundle(files: Mapping[str, bytes], out: Path | str, as_zip: bool, overwrite: bool = False) -> Path:
    """Write `files` as a directory or a zip at `out`, atomically (temp next to it, then rename)."""
    out = Path(out)
    for name in files:
        problem = unsafe_path_reason(name)
        if problem:
            raise BundleError(f"cannot write bundle: {problem}")
    if (out.exists() or out.is_symlink()) and not overwrite:
        raise BundleError(f"{out}: already exists; pass --force to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    if as_zip:
        _write_zip(files, out)
    else:
        write_directory_atomic(out, files)
    return out


def _write_zip(files: Mapping[str, bytes], out: Path) -> None:
    with atomic_file(out) as handle:
        with zipfile.ZipFile(handle, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            for name in sorted(files):
                info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
                info.external_attr = (stat.S_IFREG | 0o644) << 16
                info.compress_type = zipfile.ZIP_DEFLATED
                archive.writestr(info, files[name])
