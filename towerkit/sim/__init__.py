"""The simulator: approach trajectories, aircraft shapes, camera observations, video, datasets (their detections
drawn with the detector error model of towerkit.detect.noise)."""
