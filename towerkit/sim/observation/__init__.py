"""Observation: what the cameras measure of a flight. The aircraft mesh projected to each camera's true box
(`observe`), the detector error model of towerkit.detect.noise applied to those boxes, and datasets of boxes
written through towerkit.data (`generate_dataset`). Imports `flight`, never `rendering`."""
