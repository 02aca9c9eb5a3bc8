"""Benchmark clips: segments start at the asked distances, the index and layout are as documented, clips read back."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from towerkit.errors import DataError
from towerkit.sim.rendering.clips import render_benchmark_clips, segment_start_indices
from towerkit.sim.rendering.render import RenderConfig
from towerkit.sim.rendering.video import probe_video

from .test_render_video import reduced


def test_segment_starts_are_the_first_samples_inside_each_distance():
    dtt = np.linspace(10.0, 0.1, 991)
    starts = segment_start_indices(dtt, [10.0, 6.0, 2.0])
    assert starts == [0, int(np.nonzero(dtt <= 6.0)[0][0]), int(np.nonzero(dtt <= 2.0)[0][0])]
    assert all(dtt[s] <= d and (s == 0 or dtt[s - 1] > d) for s, d in zip(starts, [10.0, 6.0, 2.0]))
    with pytest.raises(DataError, match="never comes within"):
        segment_start_indices(dtt, [0.05])
    with pytest.raises(DataError, match="start farther out"):
        segment_start_indices(dtt[100:], [10.0])


def test_benchmark_clips_cover_the_distances(tmp_path, registry, wsss):
    cameras = [reduced(registry.camera("wsss-cam1"), "bench-cam1", 192, 108, 900.0)]
    progress = []
    clips = render_benchmark_clips(
        wsss, "02L", cameras, ["08:00"], 0.2, tmp_path, seed=5, segments_nm=(10.0, 4.0),
        config=RenderConfig(video_format="mp4v"), progress=lambda done, total: progress.append((done, total)),
    )
    assert [c.segment_nm for c in clips] == [10.0, 4.0]
    index = pd.read_csv(tmp_path / "clips.csv")
    assert index["directory"].tolist() == ["0800/10nm", "0800/04nm"]
    assert index["frames"].tolist() == [6, 6]
    assert index["start_dtt_nm"].to_numpy() == pytest.approx([10.0, 4.0], abs=0.01)
    assert np.all(index["end_dtt_nm"] < index["start_dtt_nm"])
    assert index["scenario_seed"].nunique() == 1 and index["noise_seed"].nunique() == 2
    for directory in index["directory"]:
        assert probe_video(tmp_path / directory / "bench-cam1.mp4").frames == 6
        truth = pd.read_csv(tmp_path / directory / "truth.csv")
        assert len(truth) == 6 and truth["frame"].tolist() == list(range(6))
    assert progress[-1] == (12, 12) and [d for d, _ in progress] == sorted(d for d, _ in progress)
    with pytest.raises(DataError, match="positive"):
        render_benchmark_clips(wsss, "02L", cameras, ["08:00"], 0.0, tmp_path)
