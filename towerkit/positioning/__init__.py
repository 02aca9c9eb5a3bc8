"""The positioner's contract, shared by the torch and the ONNX positioner (numpy only: no torch, no onnxruntime).

`Positioner` turns pixel boxes of any subset of the cameras into runway-frame metres (`RunwayPositions`, or one
`RunwayPosition`), with the cameras it used; the usable-range rule (towerkit.camera.usable) is applied once per
frame-set. Everything downstream (track filter, scoring, runtime rows) works in runway metres; WGS84 is computed
once where a position leaves the system (`RunwayFrame.runway_to_geodetic`).
"""

from towerkit.positioning.positioner import Box, Positioner, single_aircraft
from towerkit.positioning.result import RunwayPosition, RunwayPositions

__all__ = ["Box", "Positioner", "RunwayPosition", "RunwayPositions", "single_aircraft"]
