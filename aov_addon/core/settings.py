"""Bake settings as one frozen dataclass: the operator and the command line build it once and pass
it down; nothing below reads Blender properties. bpy cannot be imported here."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import AOVError
from .kernel import DEFAULT_NODES, FALLOFFS, MIN_NODES

# exact: clipped to the δ-ball, closed form for both falloffs; quadrature: linear as Gauss–Legendre
# over ball radii (step as exact); paper: McGuire's g(d)·form factor; split: paper on triangles
# bisected until every edge is ≤ δ/2
RULES = ("exact", "quadrature", "paper", "split")
SPLIT_EDGE = 0.5  # in units of δ

# none: one clamped sum; objects: per-object sums (front or back side, the larger) combined as
# independent occluders; union: every direction counted once (core/raymask.py)
COMPENSATIONS = ("none", "objects", "union")
DEFAULT_COMPENSATION = "union"
# occluder levels of detail (core/lod.py): True (on), False (off), or "auto": on where the scene is
# finely tessellated (``lod.wanted``). The command line and the panel default to auto; the core
# API's default stays off (exact).
LOD_MODES = {"auto": "auto", "on": True, "off": False}
LOD_NAMES = {value: name for name, value in LOD_MODES.items()}
DEFAULT_LOD = "auto"
MAX_PIXELS = 16384 * 16384


class SettingsError(AOVError, ValueError):
    """Bad settings, with a sentence that says what to change."""


@dataclass(frozen=True)
class BakeSettings:
    delta: float
    falloff: str = "linear"
    rule: str = "exact"
    nodes: int = DEFAULT_NODES
    compensation: str = DEFAULT_COMPENSATION
    lod: bool | str = False  # levels of detail (LOD_MODES): on needs the exact rule and the union

    def __post_init__(self):
        try:
            delta = float(self.delta)
        except (TypeError, ValueError):
            raise SettingsError(f"delta must be a number, got {self.delta!r}") from None
        if not math.isfinite(delta) or delta <= 0.0:
            raise SettingsError(f"delta must be a finite distance > 0 in scene units, got {self.delta!r}")
        if self.falloff not in FALLOFFS:
            raise SettingsError(f"falloff must be one of {', '.join(FALLOFFS)}, got {self.falloff!r}")
        if self.rule not in RULES:
            raise SettingsError(f"rule must be one of {', '.join(RULES)}, got {self.rule!r}")
        if self.compensation not in COMPENSATIONS:
            raise SettingsError(f"compensation must be one of {', '.join(COMPENSATIONS)}, got {self.compensation!r}")
        lod = LOD_MODES.get(self.lod, self.lod) if isinstance(self.lod, str) else self.lod
        if isinstance(lod, (bool, np.bool_)):
            lod = bool(lod)
        elif lod != "auto":
            raise SettingsError(f"lod must be one of {', '.join(LOD_MODES)} (or True, False), got {self.lod!r}")
        object.__setattr__(self, "lod", lod)
        if self.lod is True and (self.rule != "exact" or self.compensation != "union"):
            raise SettingsError(f"levels of detail need the exact rule and the union compensation, got rule "
                                f"{self.rule!r} and compensation {self.compensation!r}")
        if not MIN_NODES <= int(self.nodes) <= 16:
            raise SettingsError(f"nodes must be between {MIN_NODES} and 16, got {self.nodes!r}")


# a δ beyond this many times a scene's extent (the diagonal of its bounding box) reaches every
# occluder from every receiver: see ``for_extent``
FAR_DELTA = 1e4


def for_extent(settings: BakeSettings, extent: float) -> BakeSettings:
    """The settings a pass runs with for a scene whose receivers and occluders fit in a box of this
    diagonal. A δ far larger than the scene only divides float32 coordinates into nothing (and a
    δ of 1e30 overflows): step with δ ≥ 2·extent counts every occluder within the hemisphere, as it
    does at δ = 2·extent, so it runs there (exactly the same result); linear, 1 − t/δ, differs from
    that step limit by less than extent/δ, so beyond FAR_DELTA·extent (under 1e-4) it runs as it."""
    extent = float(extent)
    if not (math.isfinite(extent) and extent > 0.0):
        return settings
    from dataclasses import replace
    if settings.falloff == "step" and settings.delta > 2.0 * extent:
        return replace(settings, delta=2.0 * extent)
    if settings.falloff == "linear" and settings.delta > FAR_DELTA * extent:
        return replace(settings, delta=2.0 * extent, falloff="step")
    return settings


# points a piece of extent_of's work takes (bounded temporaries on a large soup)
EXTENT_CHUNK = 1 << 18


def extent_of(*point_sets) -> float:
    """The diagonal of the bounding box of the finite points of every (…, 3) array given, taken
    EXTENT_CHUNK points at a time (minima and maxima are exact: the same value as at once)."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for points in point_sets:
        points = np.asarray(points).reshape(-1, 3)
        for start in range(0, len(points), EXTENT_CHUNK):
            p = np.asarray(points[start:start + EXTENT_CHUNK], dtype=np.float64)
            finite = np.isfinite(p).all(axis=1)
            p = p if finite.all() else p[finite]   # a copy only where some point is not finite
            if len(p):
                lo, hi = np.minimum(lo, p.min(axis=0)), np.maximum(hi, p.max(axis=0))
    return float(np.linalg.norm(hi - lo)) if np.isfinite(lo).all() else 0.0


def check_resolution(width, height) -> tuple[int, int]:
    try:
        w, h = int(width), int(height)
    except (TypeError, ValueError):
        raise SettingsError(f"resolution must be whole numbers, got {width!r}×{height!r}") from None
    if w < 1 or h < 1:
        raise SettingsError(f"resolution must be at least 1×1 pixels, got {w}×{h}")
    if w > 16384 or h > 16384 or w * h > MAX_PIXELS:
        raise SettingsError(f"resolution {w}×{h} is larger than the 16384×16384 the GL pass supports")
    return w, h
