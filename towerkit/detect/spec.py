"""`DetectorSpec`: one description of a detection stage (backend, settings, mode, running mean, tiling, ROI), read by
`towerkit detect`, the detector benchmark and the runtime, and stored in a bundle as detector.json.

The backend is named, never imported by path: the stage asks the entry-point registry for it, so a bundle built
with a plugin needs that plugin installed at the tower (`towerkit bundle verify` says so). `camera_settings`
override `settings` per camera (an oracle's truth file, a per-camera threshold).

`temporal_frames` (None by default) is the running mean of frames the backend sees (`towerkit.detect.temporal`);
None means the backend's own `DetectorInfo.temporal_frames` (6 for `contrast`, 1 for the oracle).

Modes (the names `towerkit detect --mode` uses): `roi` (the paper: tiled passes until the aircraft is found,
then small tiles around where it will be), `tiled` (a full tiled pass on every frame), `direct` (the backend
sees whole frames), `auto` (`tiled` when the backend's info asks for tiles, else `direct`; resolved by
`towerkit.detect.stage.resolve_mode`). `roi` holds what the stage reads to follow the aircraft (`RoiConfig`).
"""

from __future__ import annotations

import json
from typing import Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, field_validator

from towerkit.detect.roi import RoiConfig
from towerkit.detect.tiling import TilingConfig

__all__ = ["MODES", "AssetRef", "DetectorSpec", "Mode"]

Mode = Literal["roi", "tiled", "direct", "auto"]
MODES: tuple[str, ...] = get_args(Mode)


class AssetRef(BaseModel):
    """A file a setting names, stored in the bundle (towerkit.bundle.assets): the setting then holds `path`."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    setting: str = Field(min_length=1)
    camera_id: str | None = None  # None: a common setting; else that camera's camera_settings entry
    path: str = Field(pattern=r"^assets/[^/\\]+$")  # bundle-relative
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    source_name: str = ""  # the file's name on the build machine (for people; never opened)

    @property
    def label(self) -> str:
        return f"{self.camera_id}:{self.setting}" if self.camera_id else self.setting


class DetectorSpec(BaseModel):
    """A detection stage: which backend, how it is run, how the aircraft is followed."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    backend: str = Field("contrast", min_length=1)
    settings: dict[str, Any] = {}
    camera_settings: dict[str, dict[str, Any]] = {}
    mode: Mode = "roi"
    temporal_frames: int | None = Field(None, ge=1, le=64)  # running mean fed to the backend; None: the number
    # the backend's info asks for (6 for contrast, 1 for the oracle)
    tiling: TilingConfig = TilingConfig()
    roi: RoiConfig = RoiConfig()
    #: Files the settings name, carried by the bundle (empty outside a bundle; towerkit.bundle.assets).
    assets: tuple[AssetRef, ...] = ()

    @field_validator("settings", "camera_settings")
    @classmethod
    def _json_values(cls, value: dict[str, Any]) -> dict[str, Any]:
        try:
            json.dumps(value, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"settings must be plain JSON values (strings, numbers, booleans, lists): {exc}") from None
        return value

    def settings_for(self, camera_id: str) -> dict[str, Any]:
        """The backend settings of one camera: `settings` updated by `camera_settings[camera_id]`."""
        return {**self.settings, **self.camera_settings.get(camera_id, {})}

    def with_settings(self, overrides: dict[str, Any]) -> "DetectorSpec":
        """A copy whose common settings are updated by `overrides` (the runtime's --setting k=v)."""
        assets = tuple(a for a in self.assets if a.camera_id is not None or a.setting not in overrides)
        return self.model_copy(update={"settings": {**self.settings, **overrides}, "assets": assets})

    def overridden(self, backend: str | None = None, mode: str | None = None,
                   temporal_frames: int | None = None) -> "DetectorSpec":
        """A copy running `backend` (its own default settings: these were for another backend), `mode` and/or a
        running mean of `temporal_frames` (None: keep what this spec says)."""
        update: dict[str, Any] = {}
        if backend is not None:
            update.update(backend=backend, settings={}, camera_settings={}, assets=())
        if mode is not None:
            update["mode"] = mode
        if temporal_frames is not None:
            update["temporal_frames"] = temporal_frames
        return DetectorSpec.model_validate({**self.model_dump(), **update})

    def to_json(self) -> bytes:
        """detector.json bytes; `assets` only when there are some, so a bundle without file settings stays
        readable by a towerkit from before assets (its DetectorSpec forbids unknown fields)."""
        data = self.model_dump(mode="json", exclude={"assets"} if not self.assets else None)
        return (json.dumps(data, indent=2) + "\n").encode("utf-8")
