"""A registry of one descriptor tree's `airports/` and `cameras/` with the cross-file checks.

A camera must name an airport that exists and a runway end of that airport, and stand within 30 km of it;
problems are reported per file and field.
Which tree answers is decided by towerkit.descriptors.discovery (--root, $TOWERKIT_ROOT, the working directory's
project, the shipped airports); a run directory's own copies (`RUN/descriptors/`) fill in what the tree lacks.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from towerkit.descriptors.discovery import find_root
from towerkit.descriptors.loading import field_position, load_airport, load_camera
from towerkit.descriptors.models import MAX_CAMERA_DISTANCE_M, Airport, Camera
from towerkit.errors import DescriptorError


#: A run directory's (or bundle's) copy of the descriptors it was made with, itself a descriptor tree.
RUN_DESCRIPTORS_DIR = "descriptors"


def default_root() -> Path:
    """The descriptor tree discovery picks when no --root is given (towerkit.descriptors.discovery)."""
    return find_root().path


@dataclass(frozen=True)
class Registry:
    """Validated airports and cameras of one descriptor tree, with the paths they came from."""

    root: Path
    airports: dict[str, Airport] = field(default_factory=dict)
    cameras: dict[str, Camera] = field(default_factory=dict)
    paths: dict[str, Path] = field(default_factory=dict)
    source: str = "--root"

    @classmethod
    def default(cls) -> "Registry":
        return cls.discover()

    @classmethod
    def discover(cls, root: Path | str | None = None) -> "Registry":
        """The registry of --root when given, else of the tree discovery finds (module docstring)."""
        found = find_root(root)
        return replace(cls.from_root(found.path), source=found.source)

    @classmethod
    def discover_for_run(cls, root: Path | str | None, run_dir: Path | str) -> "Registry":
        """`discover(root).with_run(run_dir)`, except that the tree's cameras may name an airport only the run
        carries (a new camera of an airport whose descriptor stayed in the run directory)."""
        carried = Path(run_dir) / RUN_DESCRIPTORS_DIR
        fallback = Registry.from_root(carried) if (carried / "airports").is_dir() else None
        found = find_root(root)
        tree = replace(cls.from_root(found.path, fallback), source=found.source)
        return tree.with_run(run_dir)

    def with_run(self, run_dir: Path | str) -> "Registry":
        """This registry plus the descriptors a run directory carries for what this one lacks (this tree wins:
        a run's copy never overrides the user's file; the model's sha256 checks catch a changed descriptor)."""
        carried = Path(run_dir) / RUN_DESCRIPTORS_DIR
        if not (carried / "airports").is_dir():
            return self
        other = Registry.from_root(carried)
        airports = {**other.airports, **self.airports}
        cameras = {**other.cameras, **self.cameras}
        paths = {**other.paths, **self.paths}
        return replace(self, airports=airports, cameras=cameras, paths=paths)

    @classmethod
    def from_root(cls, root: Path, fallback: "Registry | None" = None) -> "Registry":
        """Load every descriptor under root; all problems of all files are collected into one DescriptorError.
        `fallback`'s airports count for the cameras' cross-file checks (they are not added to this registry)."""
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
        checker = registry if fallback is None else replace(registry, airports={**fallback.airports, **airports})
        for camera in cameras.values():
            problems.extend(checker.camera_problems(camera, paths[f"camera:{camera.id}"]))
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
        distance_m = camera_distance_m(camera, airport)
        if distance_m > MAX_CAMERA_DISTANCE_M:
            return [f"{field_position(path, ('position',))}: position: camera is {distance_m / 1000:.1f} km from "
                    f"{airport.icao}'s nearest runway threshold; a tower camera is within "
                    f"{MAX_CAMERA_DISTANCE_M / 1000:g} km of its airport"]
        return []

    def check_camera(self, camera: Camera, path: Path) -> None:
        problems = self.camera_problems(camera, path)
        if problems:
            raise DescriptorError("\n".join(problems), problems)

    def airport(self, icao: str) -> Airport:
        if icao not in self.airports:
            known = ", ".join(sorted(self.airports)) or "none"
            raise DescriptorError(f"{self.root / 'airports'} ({self.source}): no airport {icao!r} (known: {known}); "
                                  "give --root or set $TOWERKIT_ROOT to another descriptor tree")
        return self.airports[icao]

    def camera(self, camera_id: str) -> Camera:
        if camera_id not in self.cameras:
            known = ", ".join(sorted(self.cameras)) or "none"
            raise DescriptorError(f"{self.root / 'cameras'} ({self.source}): no camera {camera_id!r} (known: {known}); "
                                  "give --root or set $TOWERKIT_ROOT to another descriptor tree")
        return self.cameras[camera_id]

    def cameras_at(self, icao: str, runway: str | None = None) -> list[Camera]:
        """Cameras of one airport (optionally watching one runway end), sorted by id."""
        return sorted(
            (c for c in self.cameras.values() if c.airport == icao and (runway is None or c.runway == runway)),
            key=lambda c: c.id,
        )

    def path_of(self, camera_id: str) -> Path:
        return self.paths[f"camera:{camera_id}"]


def camera_distance_m(camera: Camera, airport: Airport) -> float:
    """Geodesic distance (WGS84, pyproj) from the camera to the nearest runway threshold of its airport."""
    from pyproj import Geod

    geod = Geod(ellps="WGS84")
    p = camera.position
    return min(float(geod.inv(p.lon_deg, p.lat_deg, r.threshold.lon_deg, r.threshold.lat_deg)[2]) for r in airport.runways)
