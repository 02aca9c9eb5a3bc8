"""The positioner's contract, shared by the torch and the ONNX positioner (numpy only: no torch, no onnxruntime).

`Positioner` turns pixel boxes of any subset of the cameras into runway-frame metres (`RunwayPositions`, or one
`RunwayPosition`), with the cameras it used; the usable-range rule (towerkit.camera.usable) is applied once per
frame-set, after each camera's box-scale correction (towerkit.positioning.box_scale). Everything downstream (track filter, scoring, runtime rows) works in runway metres; WGS84 is computed
once where a position leaves the system (`RunwayFrame.runway_to_geodetic`).
"""

from towerkit.positioning.box_scale import NO_SCALE, BoxScale, scale_boxes
from towerkit.positioning.positioner import Box, Positioner, single_aircraft
from towerkit.positioning.result import RunwayPosition, RunwayPositions

__all__ = ["NO_SCALE", "Box", "BoxScale", "Positioner", "scale_boxes", "RunwayPosition", "RunwayPositions",
           "single_aircraft"]
