"""Find the airport descriptor a dataset was simulated for, and check the dataset against the descriptor tree."""

from __future__ import annotations

from towerkit.data import Dataset
from towerkit.descriptors import Airport, Camera, Registry, descriptor_sha256
from towerkit.errors import DataError


def manifest_airport(dataset: Dataset) -> tuple[str, str, str | None]:
    """(ICAO, runway, airport sha256 or None) from manifest.json; `airport` may be a code or an object."""
    manifest = dataset.manifest
    airport = manifest.get("airport")
    sha = manifest.get("airport_sha256")
    runway = manifest.get("runway")
    if isinstance(airport, dict):
        sha = airport.get("sha256", sha)
        runway = airport.get("runway", runway)
        airport = airport.get("icao")
    if not isinstance(airport, str) or not isinstance(runway, str):
        raise DataError(f"{dataset.root / 'manifest.json'}: needs airport (ICAO) and runway (got {airport!r}, {runway!r})")
    return airport, runway, sha if isinstance(sha, str) else None


def resolve_airport(dataset: Dataset, registry: Registry) -> tuple[Airport, str]:
    """The registry's airport for the dataset, refusing one whose descriptor differs from the one simulated, and
    any camera whose descriptor in the registry differs from the one the dataset's boxes came from."""
    icao, runway, sha = manifest_airport(dataset)
    airport = registry.airport(icao)
    airport.runway(runway)
    if sha and sha != descriptor_sha256(airport):
        raise DataError(
            f"{dataset.root / 'manifest.json'}: airport {icao} was simulated from another descriptor than "
            f"{registry.root / 'airports' / (icao + '.yaml')} (sha256 differs); re-simulate or use the matching tree"
        )
    for camera_id, camera_sha in dataset.camera_sha256.items():
        if camera_id in registry.cameras and camera_sha and camera_sha != descriptor_sha256(registry.cameras[camera_id]):
            raise DataError(
                f"{dataset.root / 'manifest.json'}: camera {camera_id} was simulated from another descriptor than "
                f"{registry.path_of(camera_id)} (sha256 differs); re-simulate the dataset"
            )
    return airport, runway


def dataset_cameras(dataset: Dataset, registry: Registry) -> tuple[Camera, ...]:
    """The registry's descriptors of the dataset's cameras that match what the boxes were simulated from (a run
    directory carries these); cameras the registry lacks or holds in another version are left out."""
    return tuple(
        registry.cameras[camera_id] for camera_id, sha in sorted(dataset.camera_sha256.items())
        if camera_id in registry.cameras and sha == descriptor_sha256(registry.cameras[camera_id])
    )
