"""Still previews of rendered frames for documentation: a downscaled frame with a magnified inset around the
aircraft and a strip of magnified crops at other distances (10 NM faint target to a close silhouette).

The crops are nearest-neighbour magnifications of full-resolution rendered pixels (sensor noise included; crops of
large aircraft are resampled down to the tile size), so the picture shows what a detector gets.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence

import numpy as np

from towerkit.camera import CameraModel
from towerkit.errors import DataError
from towerkit.sim.flight.aircraft import AircraftType
from towerkit.sim.observation.observe import observe_boxes
from towerkit.sim.rendering.render import RenderConfig, camera_background, render_frames, scene_sun
from towerkit.sim.flight.trajectory import Trajectory

_WHITE = (255, 255, 255)
_FONT = 0  # cv2.FONT_HERSHEY_SIMPLEX


def _index_at(trajectory: Trajectory, dtt_nm: float) -> int:
    inside = np.nonzero(trajectory.dtt_nm <= dtt_nm)[0]
    if inside.size == 0:
        raise DataError(f"the trajectory never comes within {dtt_nm} NM of touchdown")
    return int(inside[0])


def _crop(image: np.ndarray, centre: tuple[float, float], size: tuple[int, int]) -> tuple[np.ndarray, tuple[int, int]]:
    """A (h, w) crop centred near `centre`, shifted to stay inside the image; returns it and its top-left corner."""
    h, w = size
    x0 = int(np.clip(round(centre[0] - w / 2), 0, image.shape[1] - w))
    y0 = int(np.clip(round(centre[1] - h / 2), 0, image.shape[0] - h))
    return image[y0 : y0 + h, x0 : x0 + w], (x0, y0)


def _label(image: np.ndarray, text: str, origin: tuple[int, int], scale: float = 0.4) -> None:
    """White text on a dark band (readable over bright sky and dark ground alike)."""
    import cv2

    (w, h), base = cv2.getTextSize(text, _FONT, scale, 1)
    x, y = origin
    cv2.rectangle(image, (x - 3, y - h - 3), (x + w + 3, y + base + 1), (40, 40, 40), -1)
    cv2.putText(image, text, (x, y), _FONT, scale, _WHITE, 1, cv2.LINE_AA)


def preview_image(
    trajectory: Trajectory,
    camera: CameraModel,
    aircraft: AircraftType,
    time_of_day: str | dt.time,
    *,
    main_dtt_nm: float = 3.0,
    strip_dtt_nm: Sequence[float] = (10.0, 6.0, 1.0),
    preview_width_px: int = 800,
    seed: int = 0,
    config: RenderConfig = RenderConfig(),
) -> np.ndarray:
    """A BGR preview: the frame at `main_dtt_nm` scaled to `preview_width_px` (sensor noise makes PNGs large, so
    under half resolution keeps them small), an 8x inset around the aircraft, and crops at `strip_dtt_nm` (5x, or
    fitted to the tile when large), each labelled with the distance and the truth box size."""
    import cv2

    background = camera_background(camera, time_of_day, config)
    sun = scene_sun(camera, time_of_day, config)

    def shot(dtt: float) -> tuple[np.ndarray, np.ndarray, float]:
        k = _index_at(trajectory, dtt)
        piece = trajectory.slice(k, k + 1)
        (frame,) = render_frames(piece, camera, aircraft, time_of_day, seed=seed + k, config=config, background=background)
        boxes, _ = observe_boxes(piece, camera, aircraft)
        return frame, boxes[0], float(piece.dtt_nm[0])

    frame, box, dtt = shot(main_dtt_nm)
    height, width = frame.shape[:2]
    scale = preview_width_px / width
    canvas = cv2.resize(frame, (preview_width_px, int(round(height * scale))), interpolation=cv2.INTER_AREA)
    zoom = 8
    crop_h, crop_w = 20, 40
    crop, (cx0, cy0) = _crop(frame, (box[0], box[1]), (crop_h, crop_w))
    inset = cv2.resize(crop, (crop_w * zoom, crop_h * zoom), interpolation=cv2.INTER_NEAREST)
    corner = (int(cx0 * scale) - 2, int(cy0 * scale) - 2)
    cv2.rectangle(canvas, corner, (int((cx0 + crop_w) * scale) + 2, int((cy0 + crop_h) * scale) + 2), _WHITE, 1)
    ix, iy = 8, 8
    canvas[iy : iy + inset.shape[0], ix : ix + inset.shape[1]] = inset
    cv2.rectangle(canvas, (ix - 1, iy - 1), (ix + inset.shape[1], iy + inset.shape[0]), _WHITE, 1)
    _label(canvas, f"{dtt:.1f} NM, box {box[2]:.1f} x {box[3]:.1f} px (x{zoom})", (ix + 6, iy + inset.shape[0] - 8))
    _label(
        canvas,
        f"{camera.id} {camera.image_size_px[0]}x{camera.image_size_px[1]}  local {time_of_day} on "
        f"{config.date.isoformat()}: sun {sun.elevation_deg:+.1f} deg elevation, {sun.azimuth_deg:.0f} deg azimuth",
        (8, canvas.shape[0] - 10),
    )
    tiles = []
    tile_zoom = 5
    for distance in strip_dtt_nm:
        f, b, d = shot(distance)
        side = int(max(24, np.ceil(1.3 * max(b[2], b[3]))))
        tile_crop, _ = _crop(f, (b[0], b[1]), (side, side))
        magnify = cv2.INTER_NEAREST if side * 2 <= 24 * tile_zoom else cv2.INTER_AREA
        tile = cv2.resize(tile_crop, (24 * tile_zoom, 24 * tile_zoom), interpolation=magnify)
        _label(tile, f"{d:.0f} NM {b[2]:.0f} px", (5, tile.shape[0] - 6), 0.35)
        tiles.append(np.pad(tile, ((0, 0), (0, 2), (0, 0)), constant_values=255))
    if tiles:
        strip = np.concatenate(tiles, axis=1)[:, :-2]
        sx, sy = canvas.shape[1] - strip.shape[1] - 8, 8
        if sx > ix + inset.shape[1] + 8:
            canvas[sy : sy + strip.shape[0], sx : sx + strip.shape[1]] = strip
            cv2.rectangle(canvas, (sx - 1, sy - 1), (sx + strip.shape[1], sy + strip.shape[0]), _WHITE, 1)
    return canvas
