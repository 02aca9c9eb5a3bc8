"""A registry of one repository's `airports/` and `cameras/` with the cross-file checks.

A camera must name an airport that exists and a runway end of that airport; problems are reported per file and field.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from towerkit.descriptors.loading import field_position, load_airport, load_camera
from towerkit.descriptors.models import Airport, Camera
from towerkit.errors import DescriptorError


def default_root() -> Path:
    """Where the embedded descriptors live: $TOWERKIT_ROOT, else the checkout holding this package, else cwd."""
    env = os.environ.get("TOWERKIT_ROOT")
    if env:
        return Path(env)
    checkout = Path(__file__).resolve().parents[2]
    if (checkout / "airports").is_dir():
        return checkout
    return Path.cwd()


@dataclass(frozen=True)
class Registry:
    """Validated airports and cameras of one descriptor tree, with the paths they came from."""

    root: Path
    airports: dict[str, Airport] = field(default_factory=dict)
    cameras: dict[str, Camera] = field(default_factory=dict)
    paths: dict[str, Path] = field(default_factory=dict)

    @classmethod
    def default(cls) -> "Registry":
        return cls.from_root(default_root())

    @classmethod
    def from_root(cls, root: Path) -> "Registry":
        """Load every descriptor under root; all problems of all files are collected into one DescriptorError."""
        root = Path(root)
        problems: list[str] = []
        airports: dict[str, Airport] = {}
        cameras: dict[str, Camera] = {}
        paths: dict[str, Path] = {}
        for path in sorted((root / "airports").glob("*.yaml")):
            try:
                airport = load_airport(path)
            except DescriptorError as exc:
                problems.extend(exc.problems)
                continue
            if path.stem != airport.icao:
                problems.append(f"{field_position(path, ('icao',))}: icao: file name must be <ICAO>.yaml (got {airport.icao!r} in {path.name})")
            airports[airport.icao] = airport
            paths[f"airport:{airport.icao}"] = path
        for path in sorted((root / "cameras").glob("*/*.yaml")):
            try:
                camera = load_camera(path)
            except DescriptorError as exc:
                problems.extend(exc.problems)
                continue
            if camera.id in cameras:
                problems.append(f"{field_position(path, ('id',))}: id: camera id {camera.id!r} already used by {paths['camera:' + camera.id]}")
                continue
            cameras[camera.id] = camera
            paths[f"camera:{camera.id}"] = path
        registry = cls(root=root, airports=airports, cameras=cameras, paths=paths)
        for camera in cameras.values():
            problems.extend(registry.camera_problems(camera, paths[f"camera:{camera.id}"]))
        if problems:
            raise DescriptorError("\n".join(problems), problems)
        return registry

    def camera_problems(self, camera: Camera, path: Path) -> list[str]:
        """Cross-file rules for one camera: its airport exists and has the watched runway end."""
        airport = self.airports.get(camera.airport)
        if airport is None:
            known = ", ".join(sorted(self.airports)) or "none"
            return [f"{field_position(path, ('airport',))}: airport: unknown airport (known: {known}) (got {camera.airport!r})"]
        designators = [r.designator for r in airport.runways]
        if camera.runway not in designators:
            return [
                f"{field_position(path, ('runway',))}: runway: airport {airport.icao} has no such runway "
                f"(available: {', '.join(designators)}) (got {camera.runway!r})"
            ]
        return []

    def check_camera(self, camera: Camera, path: Path) -> None:
        problems = self.camera_problems(camera, path)
        if problems:
            raise DescriptorError("\n".join(problems), problems)

    def airport(self, icao: str) -> Airport:
        if icao not in self.airports:
            known = ", ".join(sorted(self.airports)) or "none"
            raise DescriptorError(f"{self.root / 'airports'}: no airport {icao!r} (known: {known})")
        return self.airports[icao]

    def camera(self, camera_id: str) -> Camera:
        if camera_id not in self.cameras:
            known = ", ".join(sorted(self.cameras)) or "none"
            raise DescriptorError(f"{self.root / 'cameras'}: no camera {camera_id!r} (known: {known})")
        return self.cameras[camera_id]

    def cameras_at(self, icao: str, runway: str | None = None) -> list[Camera]:
        """Cameras of one airport (optionally watching one runway end), sorted by id."""
        return sorted(
            (c for c in self.cameras.values() if c.airport == icao and (runway is None or c.runway == runway)),
            key=lambda c: c.id,
        )

    def path_of(self, camera_id: str) -> Path:
        return self.paths[f"camera:{camera_id}"]
