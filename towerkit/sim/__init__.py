"""The simulator: approach trajectories, aircraft shapes, camera observations, detector noise, video, datasets."""
