"""The torch-free runtime: a bundle over live camera feeds (or a detections CSV) -> WGS84 positions per frame.

Example::

    from towerkit.bundle import open_bundle
    from towerkit.runtime import open_sink, run_video

    bundle = open_bundle("WSSS-02L.tkb")
    sink = open_sink("tracks.csv", bundle.manifest.output.with_height)
    summary = run_video(bundle, {"wsss-cam1": "cam1.mp4", "wsss-cam2": "cam2.mp4"}, [sink])
    print(summary.frames, summary.located, summary.dropped)

Nothing here imports torch (a test runs a bundle with torch blocked); OpenCV and onnxruntime load on first use.
"""

from towerkit.runtime.outputs import PositionRow, open_sink
from towerkit.runtime.loop import RunSummary, RuntimeConfig, run_detections, run_sources, run_video
from towerkit.runtime.rows import RowBuilder

__all__ = ["PositionRow", "RowBuilder", "RunSummary", "RuntimeConfig", "open_sink", "run_detections", "run_sources",
           "run_video"]
