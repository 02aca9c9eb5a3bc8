"""Videos for a box-level dataset: every scenario rendered per camera by `towerkit.sim.rendering.render.render_scenario`,
from the dataset's stored truth, so the videos and boxes.csv show the same flight.

Layout: DATA/video/<scenario_id>/<camera_id>.mp4 and the renderer's truth.csv beside them. Each scenario is rendered
at its own time of day with its own seed (scenarios.csv); static backgrounds are shared by the scenarios of one time.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from towerkit.camera import CameraModel
from towerkit.data import load_dataset
from towerkit.descriptors import Airport, Camera, descriptor_sha256
from towerkit.errors import DataError
from towerkit.sim.flight.aircraft import aircraft_type
from towerkit.sim.observation.dataset import stored_trajectory

ScenarioProgress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class VideoSummary:
    """What render_dataset_videos wrote: scenario id -> camera id -> video path, and the frames per scenario."""

    videos: dict[str, dict[str, Path]]
    frames: dict[str, int]
    render_s: float


def render_dataset_videos(
    dataset_dir: Path,
    airport: Airport,
    cameras: Sequence[Camera],
    *,
    max_seconds: float | None = None,
    progress: ScenarioProgress | None = None,
) -> VideoSummary:
    """Render every scenario of the dataset for `cameras` (which must be the dataset's cameras, unchanged).

    `progress(scenario_id, frames_done, frames_total)` is called after each frame.
    """
    from towerkit.sim.rendering.render import camera_background, render_scenario

    dataset = load_dataset(dataset_dir)
    expected = {str(c["id"]): str(c.get("sha256", "")) for c in dataset.manifest["cameras"]}
    given = {c.id: descriptor_sha256(c) for c in cameras}
    if given != expected:
        raise DataError(
            f"{dataset.root}: render with the dataset's cameras {sorted(expected)} as they were when it was made "
            f"(got {sorted(given)}; a changed descriptor changes its sha256)"
        )
    models = [CameraModel.from_descriptor(c, airport) for c in sorted(cameras, key=lambda c: c.id)]
    backgrounds: dict[str, dict] = {}
    videos: dict[str, dict[str, Path]] = {}
    frames: dict[str, int] = {}
    render_s = 0.0
    for row in dataset.scenarios.itertuples(index=False):
        scenario_id, time_of_day = str(row.scenario_id), str(row.time_of_day)
        if time_of_day not in backgrounds:
            backgrounds[time_of_day] = {m.id: camera_background(m, time_of_day) for m in models}

        def report(done: int, total: int, scenario_id: str = scenario_id) -> None:
            if progress is not None:
                progress(scenario_id, done, total)

        result = render_scenario(
            stored_trajectory(dataset, scenario_id), models, aircraft_type(dataset.aircraft_of(scenario_id)), time_of_day, dataset.root / "video" / scenario_id,
            max_seconds=max_seconds, seed=int(row.seed), progress=report, backgrounds=backgrounds[time_of_day],
        )
        videos[scenario_id] = dict(result.videos)
        frames[scenario_id] = result.frames
        render_s += result.render_s
    return VideoSummary(videos, frames, render_s)
