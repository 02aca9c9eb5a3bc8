"""A site file: which feed each camera of a bundle reads, without credentials on the command line or in logs.

Why: `--video wsss-cam1=rtsp://user:password@...` puts the password in `ps`, in shell history and in every
message that names the feed. A site file names the feeds once, with `${ENV}` references for the secrets:

    # site.yaml
    cameras:
      wsss-cam1: rtsp://${CAM1_USER}:${CAM1_PASSWORD}@10.20.0.11:554/stream1
      wsss-cam2: recordings/cam2.mp4            # a file path: relative to this file's folder
    reconnect:                                  # optional (towerkit.runtime.reconnect.ReconnectConfig)
      initial_s: 0.5
      max_s: 30

`${NAME}` is replaced by the environment variable NAME (an unset one is an error naming it, never its value);
nothing else is expanded. The expanded address is only ever handed to OpenCV: every message shows the redacted
form (`redact`: user and password of a URL, and secret-looking query values such as `token=`, become `***`),
and `Scrubber` removes the expanded address and each substituted value from any error text that passes through.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Callable, Sequence
from typing import Annotated

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from towerkit.bundle.load import Bundle
from towerkit.errors import DataError, first_validation_problem
from towerkit.runtime.outputs import PositionRow, Sink
from towerkit.runtime.loop import RunSummary, RuntimeConfig, check_cameras, run_sources
from towerkit.runtime.reconnect import ReconnectConfig, ReconnectingSource

__all__ = ["Site", "SiteFeed", "SiteFile", "Scrubber", "load_site", "redact", "run_site"]

#: A site file is a few lines; anything larger is not one.
MAX_SITE_BYTES = 64 * 1024
_VARIABLE = re.compile(r"\$\{([^}]*)\}")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_USERINFO = re.compile(r"(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*://)(?P<userinfo>[^/@\s]*)@")
_SECRET_QUERY = re.compile(r"(?i)(?P<key>[?&;](?:password|passwd|pwd|pass|token|access_token|key|apikey|api_key|"
                           r"secret|auth|authorization|signature|sig|credential|credentials)=)[^&;#\s]*")


def redact(text: str) -> str:
    """`text` with URL user info and secret-looking query values replaced by `***`."""
    text = _USERINFO.sub(lambda m: f"{m['scheme']}***@", text)
    return _SECRET_QUERY.sub(lambda m: f"{m['key']}***", text)


class Scrubber:
    """Removes the given secrets (expanded addresses, substituted values) from text, longest first."""

    def __init__(self) -> None:
        self._secrets: list[tuple[str, str]] = []

    def add(self, secret: str, replacement: str = "***") -> None:
        if len(secret) >= 3 and all(secret != s for s, _ in self._secrets):
            self._secrets.append((secret, replacement))
            self._secrets.sort(key=lambda item: -len(item[0]))

    def __call__(self, text: str) -> str:
        for secret, replacement in self._secrets:
            text = text.replace(secret, replacement)
        return redact(text)


class SiteFile(BaseModel):
    """The site file's content (see the module docstring)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    cameras: Annotated[dict[str, Annotated[str, Field(min_length=1, max_length=4096)]], Field(min_length=1)]
    reconnect: ReconnectConfig = ReconnectConfig()


@dataclass(frozen=True)
class SiteFeed:
    """One camera's feed: the address to open (secret: never print it) and the form to show."""

    camera_id: str
    url: str
    display: str

    def __repr__(self) -> str:  # a stray repr() in a log must not leak the address either
        return f"SiteFeed({self.camera_id!r}, {self.display!r})"


def _expand(template: str, where: str, environ: dict[str, str], scrubber: Scrubber) -> str:
    def value(match: re.Match[str]) -> str:
        name = match.group(1)
        if not _NAME.match(name):
            raise DataError(f"{where}: ${{{name}}} is not a variable name (letters, digits, _)")
        if name not in environ:
            raise DataError(f"{where}: environment variable {name} is not set (the site file reads it with ${{{name}}})")
        scrubber.add(environ[name])
        return environ[name]

    return _VARIABLE.sub(value, template)


@dataclass(frozen=True)
class Site:
    """A loaded site file: its content, each camera's feed (expanded) and the scrubber for every message."""

    path: Path
    content: SiteFile
    feeds: tuple[SiteFeed, ...]
    scrub: Scrubber

    @property
    def camera_ids(self) -> list[str]:
        return [f.camera_id for f in self.feeds]

    def sources(self, notify: Callable[[str], None] = print) -> dict[str, ReconnectingSource]:
        """A reconnecting source per camera (nothing is opened yet: each reader thread connects on its own)."""
        quiet_opencv()
        return {f.camera_id: ReconnectingSource(f.camera_id, f.url, f.display, self.content.reconnect,
                                                lambda message: notify(self.scrub(message)), self.scrub)
                for f in self.feeds}


def load_site(path: Path | str, environ: dict[str, str] | None = None) -> Site:
    """Read and check a site file (see the module docstring). DataError (one line naming the file and field) on
    any problem; the error never holds an expanded value."""
    path = Path(path)
    environ = dict(os.environ) if environ is None else environ
    try:
        size = path.stat().st_size
    except OSError:
        raise DataError(f"site file {path}: no such file") from None
    if size > MAX_SITE_BYTES:
        raise DataError(f"site file {path}: {size} bytes; a site file is at most {MAX_SITE_BYTES} bytes")
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        raise DataError(f"site file {path}: invalid YAML ({' '.join(str(exc).split())[:200]})") from None
    try:
        site = SiteFile.model_validate(raw)
    except ValidationError as exc:
        raise DataError(f"site file {path}: {redact(first_validation_problem(exc))}") from None
    scrubber = Scrubber()
    feeds = []
    for camera_id, template in sorted(site.cameras.items()):
        url = _expand(template, f"site file {path}: cameras.{camera_id}", environ, scrubber)
        if "://" not in url and not Path(url).is_absolute():
            url = str((path.parent / url).resolve())  # a file path: relative to the site file
        scrubber.add(url, redact(template))
        feeds.append(SiteFeed(camera_id, url, redact(template)))
    return Site(path, site, tuple(feeds), scrubber)


def run_site(bundle: Bundle, site: Site, sinks: Sequence[Sink], config: RuntimeConfig | None = None,
             notify: Callable[[str], None] = print, annotate: Path | None = None,
             on_row: Callable[[PositionRow], None] | None = None) -> RunSummary:
    """`run_sources` over the site's live feeds, reconnecting (towerkit.runtime.reconnect); time_utc from the wall
    clock unless the config has a start time. Every message, error and drop reason passes the site's scrubber."""
    config = config or RuntimeConfig()
    if config.wall_clock is None:
        config = config.model_copy(update={"wall_clock": True})
    check_cameras(bundle, site.camera_ids)
    say = lambda message: notify(site.scrub(message))  # noqa: E731
    try:
        summary = run_sources(bundle, site.sources(say), sinks, config, say, annotate, on_row)
    except DataError as exc:
        raise DataError(site.scrub(str(exc))) from None
    summary.dropped = {c: site.scrub(reason) for c, reason in summary.dropped.items()}
    return summary


def quiet_opencv() -> None:
    """Silence OpenCV's and FFmpeg's own logging, which may print a stream's full address (with credentials)."""
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    import cv2

    try:
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    except AttributeError:  # an OpenCV build without the logging module
        pass
