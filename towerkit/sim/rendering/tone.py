"""From linear scene radiance to 8-bit camera pixels: auto-exposure with a gain limit, a soft shoulder, sRGB.

A tower camera exposes for the sky it sees; in twilight its gain runs out, so dawn frames stay darker and noisier
than noon ones (the sensor noise scales with the square root of the gain, see `noise_gain`).
"""

from __future__ import annotations

import numpy as np

TARGET_MEAN = 0.42  # display-linear mean the auto-exposure aims the frame at (sRGB ~ 175)
MAX_EXPOSURE = 25.0  # the gain limit; the noon sky needs ~0.6, twilight would need hundreds


def auto_exposure(radiance_rgb: np.ndarray, target_mean: float = TARGET_MEAN, max_exposure: float = MAX_EXPOSURE) -> float:
    """Exposure factor that brings the frame's mean luminance to `target_mean`, capped at `max_exposure`."""
    luminance = np.asarray(radiance_rgb, dtype=np.float64) @ np.array([0.2126, 0.7152, 0.0722])
    mean = float(np.mean(luminance))
    return float(min(target_mean / max(mean, 1e-9), max_exposure))


def noise_gain(exposure: float, reference_exposure: float = 0.6) -> float:
    """How much the sensor noise grows with gain (sqrt of the gain over the noon one, at least 1, at most 4)."""
    return float(np.clip(np.sqrt(exposure / reference_exposure), 1.0, 4.0))


def shoulder(x: np.ndarray) -> np.ndarray:
    """Soft highlight roll-off (identity-like below ~0.6, 1.0 reached asymptotically): sunlit paint does not clip."""
    x = np.maximum(np.asarray(x, dtype=np.float32), 0.0)
    knee = np.float32(0.6)
    over = np.maximum(x - knee, 0.0)
    return np.where(x <= knee, x, knee + (1.0 - knee) * over / (over + (1.0 - knee))).astype(np.float32)


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    """Display-linear [0, 1] -> sRGB-encoded [0, 1] (IEC 61966-2-1)."""
    x = np.clip(np.asarray(x, dtype=np.float32), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055).astype(np.float32)


def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    """sRGB-encoded [0, 1] -> display-linear [0, 1]."""
    x = np.clip(np.asarray(x, dtype=np.float32), 0.0, 1.0)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4)).astype(np.float32)


def encode_8bit(display_linear: np.ndarray) -> np.ndarray:
    """Display-linear RGB -> uint8 sRGB (rounded)."""
    return np.round(linear_to_srgb(display_linear) * 255.0).astype(np.uint8)


# 8-bit sRGB code -> display-linear value, for compositing into already-encoded backgrounds.
SRGB8_TO_LINEAR = srgb_to_linear(np.arange(256, dtype=np.float32) / 255.0)


def radiance_to_display(radiance_rgb: np.ndarray, exposure: float) -> np.ndarray:
    """Scene radiance -> display-linear values (exposure then the shoulder)."""
    return shoulder(np.asarray(radiance_rgb, dtype=np.float32) * np.float32(exposure))
