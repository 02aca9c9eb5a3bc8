"""Detector backends found through entry points (group `towerkit.detectors`), listed cheaply and loaded lazily.

Listing reads only distribution metadata (name, distribution, version), so `towerkit detectors list` works even
when a plugin's imports are broken or heavy. A backend is imported the first time it is asked for; if that fails
(an exception, or even `sys.exit()` in the plugin's module body),
the error is stored in the registry's error table and raised again (as `DetectorError`) each time that backend is
asked for, while every other backend keeps working. Built-in backends register through towerkit's own
pyproject entry points, exactly like third-party plugins; nothing here imports a backend by path.

Example::

    from towerkit.detect.registry import create_detector, list_detectors

    for entry in list_detectors():
        print(entry.name, entry.distribution, entry.version, entry.status)
    detector = create_detector("contrast", horizon="auto")
    trial = create_detector("my_package.detector:create")  # an unpackaged backend, by module:callable

A name with a colon that no entry point declares is read as `module:callable` and imported directly, so a backend
can be tried (`towerkit detect --detector mymod:create`) before it is packaged (docs/DETECTORS.md).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from importlib import import_module, metadata
from typing import Any

from towerkit.detect.protocol import Detector, DetectorFactory
from towerkit.errors import DetectorError, TowerkitError

__all__ = ["ENTRY_POINT_GROUP", "DetectorEntry", "DetectorRegistry", "create_detector", "default_registry",
           "installed_entry_points", "list_detectors", "settings_schema"]

ENTRY_POINT_GROUP = "towerkit.detectors"


@dataclass(frozen=True)
class DetectorEntry:
    """One registered backend as listing sees it; `status` is "available", "loaded" or "error"."""

    name: str
    target: str  # "module:attribute" the entry point names
    distribution: str
    version: str
    status: str = "available"
    error: str | None = None


def installed_entry_points() -> list[metadata.EntryPoint]:
    """Entry points of ENTRY_POINT_GROUP, one distribution per name: the first on sys.path that declares any.

    `importlib.metadata.entry_points()` keeps only the first distribution of each name, so a stale
    `towerkit.egg-info` in the working directory (a build leftover) would hide the installed metadata and
    with it every built-in backend; a copy that declares nothing in this group is skipped instead."""
    seen: set[str] = set()
    found: list[metadata.EntryPoint] = []
    for dist in metadata.distributions():
        name = (dist.metadata["Name"] or "").lower().replace("_", "-")
        eps = [ep for ep in dist.entry_points if ep.group == ENTRY_POINT_GROUP]
        if eps and name not in seen:
            seen.add(name)
            found.extend(eps)
    return found


def _dist_of(ep: metadata.EntryPoint) -> tuple[str, str]:
    dist = getattr(ep, "dist", None)
    if dist is None:
        return "unknown", "unknown"
    return str(dist.metadata["Name"] or dist.name), str(dist.version)


class DetectorRegistry:
    """Backends of one set of entry points (by default those installed in this Python environment)."""

    def __init__(self, entry_points: Iterable[metadata.EntryPoint] | None = None) -> None:
        eps = list(installed_entry_points() if entry_points is None else entry_points)
        by_name: dict[str, list[tuple[metadata.EntryPoint, str, str]]] = {}
        for ep in eps:
            dist, version = _dist_of(ep)
            seen = by_name.setdefault(ep.name, [])
            if not any(d == dist and e.value == ep.value for e, d, _ in seen):  # same dist seen twice on sys.path
                seen.append((ep, dist, version))
        self._entry_points: dict[str, metadata.EntryPoint] = {}
        self._entries: dict[str, DetectorEntry] = {}
        self._factories: dict[str, DetectorFactory] = {}
        for name in sorted(by_name):
            candidates = by_name[name]
            ep, dist, version = candidates[0]
            entry = DetectorEntry(name=name, target=ep.value, distribution=dist, version=version)
            if len(candidates) > 1:
                candidates = sorted(candidates, key=lambda c: (c[1], c[0].value))
                owners = " and ".join(f"{d} {v} ({e.value})" for e, d, v in candidates)
                entry = replace(entry, distribution=", ".join(d for _, d, _ in candidates), status="error",
                                error=f"duplicate detector name {name!r}: registered by {owners}; "
                                      "uninstall or rename one of them")
            self._entries[name] = entry
            self._entry_points[name] = ep

    # listing ------------------------------------------------------------------------------------------------
    def names(self) -> list[str]:
        """Registered backend names, sorted."""
        return list(self._entries)

    def entries(self) -> list[DetectorEntry]:
        """Every backend with its current status; imports nothing."""
        return list(self._entries.values())

    def check(self) -> list[DetectorEntry]:
        """Import every backend (to surface broken plugins) and return the updated entries."""
        for name in self._entries:
            try:
                self.factory(name)
            except DetectorError:
                pass
        return self.entries()

    # loading ------------------------------------------------------------------------------------------------
    def entry(self, name: str) -> DetectorEntry:
        """The entry called `name`; unknown names raise DetectorError listing what is available."""
        if name not in self._entries and _is_target(name):
            self._entries[name] = DetectorEntry(name=name, target=name, distribution="(module:callable, not installed)",
                                                version="-")
        try:
            return self._entries[name]
        except KeyError:
            available = ", ".join(self._entries) or "none (is towerkit installed? run `pip install -e .`)"
            raise DetectorError(f"unknown detector {name!r}; available: {available}") from None

    def factory(self, name: str) -> DetectorFactory:
        """Import the backend `name` once and return its factory; a failed import is stored and raised again."""
        entry = self.entry(name)
        if entry.status == "error":
            raise DetectorError(f"detector {name!r} cannot be used: {entry.error}")
        if name not in self._factories:
            try:
                loaded = self._entry_points[name].load() if name in self._entry_points else _load_target(name)
                if not callable(loaded):
                    raise TypeError(f"{entry.target} is a {type(loaded).__name__}, not a factory callable")
            except (Exception, SystemExit) as exc:  # any failure of third-party code (even sys.exit at import):
                # record it, keep the others usable
                message = f"{entry.target} from {entry.distribution} {entry.version} failed to load: " \
                          f"{type(exc).__name__}: {exc}"
                self._entries[name] = replace(entry, status="error", error=message)
                raise DetectorError(f"detector {name!r} cannot be used: {message}") from exc
            self._factories[name] = loaded
            self._entries[name] = replace(entry, status="loaded")
        return self._factories[name]

    def create(self, name: str, **settings: Any) -> Detector:
        """Build detector `name` from `settings`; bad settings raise DetectorError naming the backend."""
        factory = self.factory(name)
        try:
            detector = factory(**settings)
        except TowerkitError:  # already says what is wrong (a missing model file, a bad truth CSV)
            raise
        except (TypeError, ValueError) as exc:  # unknown keyword, pydantic validation: the user's settings
            raise DetectorError(f"detector {name!r} rejected settings {sorted(settings)}: {_one_line(exc)}") from exc
        if not callable(detector) or not hasattr(detector, "info"):
            raise DetectorError(f"detector {name!r}: factory {self._entries[name].target} returned "
                                f"{type(detector).__name__}, which lacks __call__ or info (see Detector protocol)")
        return detector


def _is_target(name: str) -> bool:
    module, sep, attribute = name.partition(":")
    return bool(sep and module and attribute)


def _load_target(target: str) -> Any:
    """`package.module:attribute.path` -> the object (like an entry point's value)."""
    module, _, attribute = target.partition(":")
    loaded: Any = import_module(module)
    for part in attribute.split("."):
        loaded = getattr(loaded, part)
    return loaded


def settings_schema(factory: Any) -> dict[str, Any] | None:
    """JSON schema of a backend's settings: its factory's `settings_model` (a pydantic model), None when the
    backend declares none (`towerkit detectors show NAME`)."""
    model = getattr(factory, "settings_model", None)
    return model.model_json_schema() if hasattr(model, "model_json_schema") else None


def _one_line(exc: Exception) -> str:
    """A settings error in one line: pydantic's per-field errors joined, anything else as is."""
    errors = getattr(exc, "errors", None)
    if callable(errors):
        try:
            parts = []
            for e in errors():
                field = ".".join(str(p) for p in e.get("loc", ())) or "settings"
                if e.get("type") == "extra_forbidden":
                    parts.append(f"{field}: unknown setting")
                else:
                    parts.append(f"{field}: {e.get('msg')} (got {e.get('input')!r})")
            return "; ".join(parts)
        except TypeError:
            pass
    return " ".join(str(exc).split())


_DEFAULT: DetectorRegistry | None = None


def default_registry(refresh: bool = False) -> DetectorRegistry:
    """The registry of this environment's entry points, built on first use (pass refresh after installs)."""
    global _DEFAULT
    if _DEFAULT is None or refresh:
        _DEFAULT = DetectorRegistry()
    return _DEFAULT


def list_detectors(check: bool = False) -> list[DetectorEntry]:
    """Installed backends; `check=True` also imports each one so broken plugins show their error."""
    registry = default_registry()
    return registry.check() if check else registry.entries()


def create_detector(name: str, **settings: Any) -> Detector:
    """Build the installed backend `name` with `settings` (see each backend's settings model)."""
    return default_registry().create(name, **settings)
