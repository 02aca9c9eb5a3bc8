"""`--annotate OUT.mp4`: the camera feeds side by side with the boxes and the predicted position (paper Fig. 1).

Each camera keeps its cell for the whole video (a dropped camera's cell turns black with the reason). In each
cell: the chosen box (green), the other detections (yellow), and the predicted position projected into that
camera (magenta cross; with a 2-D model the height is the nominal glide path's, said on the banner). With a truth
table (frame -> lat, lon, h_ell) the true position is drawn too (cyan) and the banner shows both, like Fig. 1.
The file is written as `<name>.partial.mp4` and renamed at the end of a complete run (an interrupted run
leaves the partial file).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from towerkit.bundle.load import Bundle
from towerkit.detect.detections import Detections
from towerkit.errors import DataError
from towerkit.runtime.outputs import PositionRow

GREEN, YELLOW, MAGENTA, CYAN, WHITE = (60, 220, 60), (0, 220, 255), (255, 60, 255), (255, 220, 0), (255, 255, 255)


def mosaic_layout(n: int, width_px: int, height_px: int) -> tuple[int, int, float]:
    """(columns, rows, scale) of the grid of n camera cells: one at full size (at most 1920 wide), two side by
    side at half size, three or four 2 x 2 at half size, more in rows of three at a third."""
    if n == 1:
        return 1, 1, min(1.0, 1920 / width_px)
    if n <= 4:
        columns = 2
        return columns, -(-n // columns), 0.5 * min(1.0, 1920 / width_px)
    return 3, -(-n // 3), min(1.0, 1920 / width_px) / 3


class Annotator:
    """Writes the annotated video frame by frame."""

    def __init__(self, path: Path | str, bundle: Bundle, camera_ids: Sequence[str], fps: float,
                 truth: Mapping[int, tuple[float, float, float]] | None = None) -> None:
        import cv2

        from towerkit.camera import CameraModel

        self.path = Path(path)
        if self.path.suffix.lower() not in (".mp4", ".avi"):
            raise DataError(f"--annotate {self.path}: use a .mp4 (or .avi) file name")
        self.camera_ids = tuple(camera_ids)
        self.models = {c: CameraModel.from_descriptor(bundle.camera(c), bundle.airport) for c in self.camera_ids}
        self.runway_frame = bundle.runway_frame()
        self.with_height = bundle.manifest.output.with_height
        self.truth = dict(truth or {})
        first = bundle.camera(self.camera_ids[0]).intrinsics
        self.columns, self.rows, self.scale = mosaic_layout(len(self.camera_ids), first.width_px, first.height_px)
        self.cell = (int(round(first.width_px * self.scale)), int(round(first.height_px * self.scale)))
        self.banner_px = 56
        size = (self.cell[0] * self.columns, self.cell[1] * self.rows + self.banner_px)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.partial = self.path.with_name(f"{self.path.stem}.partial{self.path.suffix}")
        fourcc = cv2.VideoWriter_fourcc(*("mp4v" if self.path.suffix.lower() == ".mp4" else "MJPG"))
        self.writer = cv2.VideoWriter(str(self.partial), fourcc, float(fps), size)
        if not self.writer.isOpened():
            raise DataError(f"--annotate {self.path}: OpenCV cannot write this video")
        self.size = size
        self._frames = 0

    def _project(self, camera_id: str, lat: float, lon: float, h_ell: float) -> tuple[float, float] | None:
        u, v, z = self.models[camera_id].geodetic_to_pixel(lat, lon, h_ell)
        return (float(u), float(v)) if float(z) > 0 else None

    def _height(self, row: PositionRow) -> float:
        if row.h_ell_m is not None:
            return row.h_ell_m
        return float(self.runway_frame.glide_path_up_m(row.along_m)) + self.runway_frame.threshold_h_ell_m

    def add(self, images: Mapping[str, np.ndarray], detections: Mapping[str, Detections],
            chosen: Mapping[str, np.ndarray], row: PositionRow) -> None:
        import cv2

        canvas = np.zeros((self.size[1], self.size[0], 3), dtype=np.uint8)
        truth = self.truth.get(row.frame)
        for index, camera_id in enumerate(self.camera_ids):
            x0 = (index % self.columns) * self.cell[0]
            y0 = (index // self.columns) * self.cell[1]
            image = images.get(camera_id)
            if image is None:
                cv2.putText(canvas, f"{camera_id}: no feed", (x0 + 20, y0 + 40), cv2.FONT_HERSHEY_SIMPLEX, 0.8, WHITE, 2)
                continue
            if image.ndim == 2:  # decoded to grey for the detector (towerkit.detect.decode)
                image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
            cell = cv2.resize(image, self.cell, interpolation=cv2.INTER_AREA) if self.scale != 1.0 else image.copy()
            dets = detections.get(camera_id)
            if dets is not None:
                for box in dets.xywh:
                    _rectangle(cell, box, self.scale, YELLOW, 1)
            if camera_id in chosen:
                _rectangle(cell, chosen[camera_id], self.scale, GREEN, 2)
            if row.located:
                pixel = self._project(camera_id, row.lat_deg, row.lon_deg, self._height(row))
                if pixel is not None:
                    _cross(cell, pixel, self.scale, MAGENTA, "PRED")
            if truth is not None:
                pixel = self._project(camera_id, *truth)
                if pixel is not None:
                    _cross(cell, pixel, self.scale, CYAN, "GT")
            cv2.putText(cell, f"{camera_id}  frame {row.frame}  t {row.t_s:.2f} s", (12, 28),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.7, WHITE, 2)
            canvas[y0:y0 + self.cell[1], x0:x0 + self.cell[0]] = cell
        self._banner(canvas, row, truth)
        self.writer.write(canvas)
        self._frames += 1

    def _banner(self, canvas: np.ndarray, row: PositionRow, truth: tuple[float, float, float] | None) -> None:
        import cv2

        top = canvas.shape[0] - self.banner_px
        if row.located:
            text = (f"PRED {row.lat_deg:.5f}, {row.lon_deg:.5f}  {row.dtt_nm:.2f} NM to touchdown  "
                    f"cameras {'+'.join(row.cameras)}" + ("" if self.with_height else "  (height: glide path)"))
        else:
            text = "PRED -- (no camera detected the aircraft)"
        cv2.putText(canvas, text, (12, top + 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, MAGENTA, 2)
        if truth is not None:
            cv2.putText(canvas, f"GT   {truth[0]:.5f}, {truth[1]:.5f}", (12, top + 46), cv2.FONT_HERSHEY_SIMPLEX, 0.6, CYAN, 2)

    def close(self, complete: bool = True, keep: bool = True) -> Path:
        """Finish the file. A complete run's video moves into place; an incomplete run's stays at its partial
        name (returned), or is removed with `keep=False` (nothing was drawn worth keeping)."""
        if self.writer is not None:
            self.writer.release()
            self.writer = None
            if complete and self._frames:
                os.replace(self.partial, self.path)
                return self.path
            if not keep or not self._frames:
                self.partial.unlink(missing_ok=True)
        return self.partial


def _rectangle(image: np.ndarray, box: np.ndarray, scale: float, colour: tuple[int, int, int], thickness: int) -> None:
    import cv2

    x, y, w, h = (float(v) * scale for v in box)
    w, h = max(w, 10.0), max(h, 10.0)  # a 3-px aircraft at half scale still gets a visible box
    cv2.rectangle(image, (int(round(x - w / 2)), int(round(y - h / 2))), (int(round(x + w / 2)), int(round(y + h / 2))),
                  colour, thickness)


def _cross(image: np.ndarray, pixel: tuple[float, float], scale: float, colour: tuple[int, int, int], label: str) -> None:
    import cv2

    u, v = int(round(pixel[0] * scale)), int(round(pixel[1] * scale))
    cv2.drawMarker(image, (u, v), colour, cv2.MARKER_CROSS, 18, 2)
    dy = -10 if label == "PRED" else 22  # PRED above, GT below: the two labels never overlap
    cv2.putText(image, label, (u + 10, v + dy), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1)
