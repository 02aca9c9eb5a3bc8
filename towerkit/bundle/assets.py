"""Detector assets: files a detector setting names (an onnx-yolo `model=`, a label map) travel inside the bundle.

Why: a bundle is what a tower site installs. A setting holding the build machine's path (`model=/home/me/yolo.onnx`)
breaks as soon as the bundle is copied, and nothing could check that the weights are the ones it was built with.

At build time (`collect_assets`) every string setting, common or per camera, that names an existing file is read,
stored as `assets/<file name>` (`assets/<sha256[:12]>-<file name>` when two different files share a name) and
recorded in detector.json's `assets` with its sha256; the setting itself then holds that bundle-relative path. The
file is listed in the manifest like every other file, so `open_bundle` (and `verify`, `run`) refuse a bundle whose
asset is missing or altered. At load time (`resolve_assets`) the settings are pointed at the asset inside the
bundle: the file itself in a directory bundle, a private copy of the verified bytes for a zip (nothing else of a
zip is ever extracted). `outside_files` names settings that still point outside the bundle (a bundle built
before assets existed): `verify` fails on them.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path
from typing import Any

from towerkit.bundle.archive import BundleFiles
from towerkit.detect.spec import AssetRef, DetectorSpec
from towerkit.errors import BundleError

ASSET_DIR = "assets"

#: Private copies of zip bundles' assets, removed when the interpreter exits (TemporaryDirectory's finaliser).
_EXTRACTED: dict[tuple[str, str], tempfile.TemporaryDirectory] = {}


def _settings_of(spec: DetectorSpec) -> list[tuple[str | None, dict[str, Any]]]:
    """(camera id or None for the common settings, settings) of a spec."""
    return [(None, spec.settings), *sorted(spec.camera_settings.items())]


def _file_value(value: Any) -> Path | None:
    if not isinstance(value, str) or not value or "\x00" in value or len(value) > 4096:
        return None
    path = Path(value).expanduser()
    try:
        return path if path.is_file() else None
    except OSError:
        return None


def collect_assets(spec: DetectorSpec) -> tuple[DetectorSpec, dict[str, bytes]]:
    """The spec with every file-valued setting replaced by its bundle path, and the files to add (path -> bytes)."""
    files: dict[str, bytes] = {}
    by_digest: dict[str, str] = {}
    refs: list[AssetRef] = []
    rewritten: dict[str | None, dict[str, Any]] = {}
    for camera_id, settings in _settings_of(spec):
        updated = dict(settings)
        for key, value in sorted(settings.items()):
            source = _file_value(value)
            if source is None:
                continue
            try:
                data = source.read_bytes()
            except OSError as exc:
                raise BundleError(f"detector setting {key}={value}: cannot read the file ({exc.strerror or exc})") from None
            digest = hashlib.sha256(data).hexdigest()
            path = by_digest.get(digest)
            if path is None:
                path = f"{ASSET_DIR}/{source.name}"
                if path in files:  # another file of the same name
                    path = f"{ASSET_DIR}/{digest[:12]}-{source.name}"
                files[path] = data
                by_digest[digest] = path
            refs.append(AssetRef(setting=key, camera_id=camera_id, path=path, sha256=digest, source_name=source.name))
            updated[key] = path
        rewritten[camera_id] = updated
    if not refs:
        return spec, {}
    camera_settings = {c: s for c, s in rewritten.items() if c is not None}
    return spec.model_copy(update={"settings": rewritten[None], "camera_settings": camera_settings,
                                   "assets": tuple(refs)}), files


def check_assets(spec: DetectorSpec, files: BundleFiles) -> None:
    """Each recorded asset is in the bundle with its sha256 and the setting still names it (BundleError)."""
    for ref in spec.assets:
        if ref.path not in files.files:
            raise BundleError(f"{files.location}: detector asset {ref.path!r} (setting {ref.label}) is missing")
        digest = hashlib.sha256(files.files[ref.path]).hexdigest()
        if digest != ref.sha256:
            raise BundleError(f"{files.location}: detector asset {ref.path!r} (setting {ref.label}) was altered "
                              f"(sha256 {digest[:12]}..., detector.json records {ref.sha256[:12]}...)")
        settings = spec.settings if ref.camera_id is None else spec.camera_settings.get(ref.camera_id, {})
        if settings.get(ref.setting) != ref.path:
            raise BundleError(f"{files.location}: detector.json: setting {ref.label} is {settings.get(ref.setting)!r}, "
                              f"not its asset {ref.path!r}")


def resolve_assets(spec: DetectorSpec, files: BundleFiles) -> DetectorSpec:
    """The spec with each asset setting pointing at the asset inside the bundle (see the module docstring)."""
    if not spec.assets:
        return spec
    check_assets(spec, files)
    root = Path(files.location) if files.kind == "directory" else _extract(spec, files)
    settings = dict(spec.settings)
    camera_settings = {c: dict(s) for c, s in spec.camera_settings.items()}
    for ref in spec.assets:
        target = settings if ref.camera_id is None else camera_settings[ref.camera_id]
        target[ref.setting] = str((root / ref.path).resolve())
    return spec.model_copy(update={"settings": settings, "camera_settings": camera_settings})


def _extract(spec: DetectorSpec, files: BundleFiles) -> Path:
    """A private (0700) directory holding the assets' verified bytes, one per bundle and asset set."""
    key = (str(Path(files.location).resolve()), ",".join(sorted(f"{r.path}:{r.sha256}" for r in spec.assets)))
    held = _EXTRACTED.get(key)
    if held is None:
        held = tempfile.TemporaryDirectory(prefix="towerkit-assets-")
        for path in sorted({r.path for r in spec.assets}):
            target = Path(held.name) / path  # bundle paths are checked relative POSIX paths (manifest.FileEntry)
            target.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "wb") as handle:
                handle.write(files.files[path])
        _EXTRACTED[key] = held
    return Path(held.name)


def outside_files(spec: DetectorSpec) -> list[str]:
    """`key=value` of settings that are absolute paths outside the bundle's assets (built before assets existed,
    or edited by hand): such a bundle depends on the machine it was built on."""
    assets = {(r.camera_id, r.setting) for r in spec.assets}
    found = []
    for camera_id, settings in _settings_of(spec):
        for key, value in sorted(settings.items()):
            if (camera_id, key) in assets or not isinstance(value, str) or not os.path.isabs(os.path.expanduser(value)):
                continue
            exists = _file_value(value) is not None
            where = f"{camera_id}:" if camera_id else ""
            found.append(f"{where}{key}={value} ({'a file outside the bundle' if exists else 'no such file'})")
    return found
