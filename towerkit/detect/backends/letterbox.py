"""Letterbox: fit an image into a fixed network input keeping its aspect ratio, and map boxes back exactly.

The image is scaled by r = min(W_in / w, H_in / h) to (round(w r), round(h r)), then padded to the input size with
grey (114, as YOLO trains with), the padding split evenly (the odd pixel at the right/bottom). Rounding makes the
real scale differ per axis (sx = new_w / w, sy = new_h / h), and the inverse uses those exact values.

Coordinates: YOLO reports boxes in continuous input coordinates (0 = the left edge of the input), towerkit in
pixel-centre coordinates (0 = the centre of the first pixel, docs/CONVENTIONS.md section 4). So
    x_frame = (u - pad_left) / sx - 0.5,   w_frame = w_in / sx,   and the same for y with sy, pad_top.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Letterbox", "letterbox", "letterbox_params", "unletterbox_xywh"]


@dataclass(frozen=True)
class Letterbox:
    """How one image was fitted into the input: per-axis scale, new size and padding (px)."""

    scale_x: float
    scale_y: float
    new_width_px: int
    new_height_px: int
    pad_left_px: int
    pad_top_px: int
    input_width_px: int
    input_height_px: int


def letterbox_params(width_px: int, height_px: int, input_width_px: int, input_height_px: int) -> Letterbox:
    """The letterbox fitting a width x height image into input_width x input_height."""
    r = min(input_width_px / width_px, input_height_px / height_px)
    new_w = min(max(int(round(width_px * r)), 1), input_width_px)
    new_h = min(max(int(round(height_px * r)), 1), input_height_px)
    return Letterbox(new_w / width_px, new_h / height_px, new_w, new_h, (input_width_px - new_w) // 2,
                     (input_height_px - new_h) // 2, input_width_px, input_height_px)


def letterbox(image: np.ndarray, input_width_px: int, input_height_px: int, fill: int = 114
              ) -> tuple[np.ndarray, Letterbox]:
    """A new input_height x input_width x C image holding `image` letterboxed, and the parameters."""
    import cv2

    h, w = image.shape[:2]
    box = letterbox_params(w, h, input_width_px, input_height_px)
    out = np.full((input_height_px, input_width_px, *image.shape[2:]), fill, dtype=image.dtype)
    resized = image if (box.new_width_px, box.new_height_px) == (w, h) else cv2.resize(
        image, (box.new_width_px, box.new_height_px), interpolation=cv2.INTER_LINEAR)
    out[box.pad_top_px:box.pad_top_px + box.new_height_px, box.pad_left_px:box.pad_left_px + box.new_width_px] = \
        resized
    return out, box


def unletterbox_xywh(xywh_input: np.ndarray, box: Letterbox) -> np.ndarray:
    """Boxes (N, 4) centre/size in continuous input coordinates -> the original image's pixel-centre coordinates."""
    xywh = np.asarray(xywh_input, dtype=np.float64).reshape(-1, 4)
    out = np.empty_like(xywh)
    out[:, 0] = (xywh[:, 0] - box.pad_left_px) / box.scale_x - 0.5
    out[:, 1] = (xywh[:, 1] - box.pad_top_px) / box.scale_y - 0.5
    out[:, 2] = xywh[:, 2] / box.scale_x
    out[:, 3] = xywh[:, 3] / box.scale_y
    return out
