"""The simulator, split by job into three subpackages that import only downwards:

    flight       trajectories, aircraft types and meshes, attitude, profiles, scenarios
    observation  the mesh projected to boxes, detector noise (towerkit.detect.noise) applied, datasets of boxes
    rendering    raster, sky, sun, tone, images, video, clips, previews, dataset videos

`towerkit simulate` uses flight + observation; `towerkit render` and `simulate --render` use rendering.
"""
