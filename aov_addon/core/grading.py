"""The artist's grading of a baked accessibility: intensity and contrast.

bpy cannot be imported here. ``a' = (1 − min(1, intensity · (1 − a)))^contrast``: intensity scales
the occlusion (2: twice as dark, clamped at black), contrast is a power on the result (above 1:
darker mid-tones, the open areas stay white). At (1, 1) the values are returned unchanged, bit for
bit. Grading is applied to what a bake writes (images, files, attributes); the JSON's numbers and
the check against Cycles are of the ungraded accessibility.
"""
from __future__ import annotations

import math

import numpy as np

from .settings import SettingsError

MAX_INTENSITY = 16.0
MIN_CONTRAST, MAX_CONTRAST = 0.05, 16.0


def check_grading(intensity: float, contrast: float) -> tuple[float, float]:
    """(intensity, contrast) as floats, or a SettingsError that says what to change."""
    try:
        intensity, contrast = float(intensity), float(contrast)
    except (TypeError, ValueError):
        raise SettingsError("intensity and contrast must be numbers") from None
    if not (math.isfinite(intensity) and 0.0 <= intensity <= MAX_INTENSITY):
        raise SettingsError(f"intensity must be 0 to {MAX_INTENSITY:g}, got {intensity}")
    if not (math.isfinite(contrast) and MIN_CONTRAST <= contrast <= MAX_CONTRAST):
        raise SettingsError(f"contrast must be {MIN_CONTRAST:g} to {MAX_CONTRAST:g}, got {contrast}")
    return intensity, contrast


def is_identity(intensity: float, contrast: float) -> bool:
    return float(intensity) == 1.0 and float(contrast) == 1.0


def grade(accessibility: np.ndarray, intensity: float = 1.0, contrast: float = 1.0) -> np.ndarray:
    """``accessibility`` (any shape, in [0, 1]) graded, float32; unchanged at (1, 1)."""
    a = np.asarray(accessibility)
    if is_identity(intensity, contrast):
        return a
    occlusion = np.minimum(1.0, intensity * (1.0 - a.astype(np.float64)))
    return np.power(np.clip(1.0 - occlusion, 0.0, 1.0), contrast).astype(np.float32)


def report(intensity: float, contrast: float) -> dict:
    """The JSON's ``grading`` (empty at the identity)."""
    return {} if is_identity(intensity, contrast) else {"grading": {"intensity": float(intensity),
                                                                    "contrast": float(contrast)}}
