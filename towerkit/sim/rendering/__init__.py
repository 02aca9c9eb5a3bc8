"""Rendering: images and video of a flight. Raster of the mesh, sky, sun, tone mapping, one image per frame index
(`frame`), video writing, benchmark clips, previews and per-scenario dataset videos. Imports `flight` and
`observation`."""
