"""Triangle soups and the camera, as plain arrays: the contract between extraction and the engine.

bpy cannot be imported here: this module is read by the engine, the tests and the command line
alike, with no Blender present.

Shapes and dtypes are in each field's comment. World positions are float64 so that a scene far from
the origin keeps its precision until the engine makes them camera-relative.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .alpha import TriangleAlpha

OBJECT_FALLOFFS = ("scene", "linear", "step")   # the codes of TriangleSoup.object_falloffs


@dataclass
class TriangleSoup:
    """Every triangle of a scene, flattened.

    positions : (n, 3, 3) float64   world-space corners
    normals   : (n, 3, 3) float32   world-space shading normals per corner (unit length)
    object_index : (n,) int32       index into ``object_names``
    material_index : (n,) int32
    two_sided : (n,) bool           True: occludes from both sides (open geometry); False: only
                                     receivers in front of the face see it (closed meshes)
    casts     : (n,) bool           the triangle occludes
    receives  : (n,) bool           the triangle's surface receives occlusion
    valid     : (n,) bool           finite corners and non-zero area
    object_names : list[str]
    object_scales : (objects,) float64 or None  each object's distance scale as an occluder: it
                                     occludes within δ times it (None: 1 for every object)
    object_falloffs : (objects,) int8 or None  each object's falloff as an occluder: 0 the bake's,
                                     1 linear, 2 step (``OBJECT_FALLOFFS``; None: the bake's for all)
    alpha     : ``alpha.TriangleAlpha`` or None  each triangle's material alpha as an occluder
                                     (None: every one opaque; a constant 0 does not cast)
    """

    positions: np.ndarray
    normals: np.ndarray
    object_index: np.ndarray
    material_index: np.ndarray
    two_sided: np.ndarray
    casts: np.ndarray
    receives: np.ndarray
    object_names: list = field(default_factory=list)
    valid: np.ndarray | None = None
    object_scales: np.ndarray | None = None
    object_falloffs: np.ndarray | None = None
    alpha: TriangleAlpha | None = None
    warnings: list = field(default_factory=list)
    """sentences about what extraction could not model (e.g. a material's alpha graph)"""

    def __post_init__(self):
        self.positions = np.asarray(self.positions, dtype=np.float64).reshape(-1, 3, 3)
        n = len(self.positions)
        self.normals = np.asarray(self.normals, dtype=np.float32).reshape(n, 3, 3)
        self.object_index = np.asarray(self.object_index, dtype=np.int32).reshape(n)
        self.material_index = np.asarray(self.material_index, dtype=np.int32).reshape(n)
        self.two_sided = np.asarray(self.two_sided, dtype=bool).reshape(n)
        self.casts = np.asarray(self.casts, dtype=bool).reshape(n)
        self.receives = np.asarray(self.receives, dtype=bool).reshape(n)
        if self.valid is None:
            self.valid = valid_triangles(self.positions)
        self.valid = np.asarray(self.valid, dtype=bool).reshape(n)
        if self.object_scales is not None:
            self.object_scales = np.asarray(self.object_scales, dtype=np.float64).reshape(-1)
            if np.all(self.object_scales == 1.0):
                self.object_scales = None   # the same soup as one without scales
        if self.object_falloffs is not None:
            self.object_falloffs = np.asarray(self.object_falloffs, dtype=np.int8).reshape(-1)
            if np.all(self.object_falloffs == 0):
                self.object_falloffs = None
        if self.alpha is not None:
            if len(self.alpha) != n:
                raise ValueError(f"alpha has {len(self.alpha)} rows for {n} triangles")
            self.casts = self.casts & ~self.alpha.transparent
            if not self.alpha.any_masked:
                self.alpha = None   # the same soup as an opaque one

    def per_triangle(self, per_object: np.ndarray | None, rows=slice(None)) -> np.ndarray | None:
        """(n,) (or the ``rows``') of a per-object array, None for None."""
        if per_object is None:
            return None
        return per_object[np.clip(self.object_index[rows], 0, len(per_object) - 1)]

    @property
    def valid_positions(self) -> np.ndarray:
        """(v, 3, 3) the valid triangles' positions: the array itself where every one is valid (no
        copy of a large soup)."""
        return self.positions if self.valid.all() else self.positions[self.valid]

    @property
    def alpha_masked(self) -> np.ndarray:
        """(n,) bool: the triangles whose alpha is not 1 everywhere (all False without alpha)."""
        return np.zeros(len(self), bool) if self.alpha is None else self.alpha.masked

    @property
    def triangle_scales(self) -> np.ndarray | None:
        """(n,) float64 each triangle's object's distance scale, or None where every one is 1."""
        return self.per_triangle(self.object_scales)

    def triangle_steps(self, falloff: str) -> np.ndarray | None:
        """(n,) bool whether each triangle occludes with the step falloff in a bake of ``falloff``,
        or None where every triangle's is the bake's."""
        return steps_of(self.per_triangle(self.object_falloffs), falloff)

    def __len__(self) -> int:
        return len(self.positions)

    @classmethod
    def empty(cls) -> "TriangleSoup":
        z = np.zeros((0, 3, 3))
        e = np.zeros(0)
        return cls(z, z, e, e, e, e, e)

    @classmethod
    def concatenate(cls, soups: list["TriangleSoup"]) -> "TriangleSoup":
        soups = [s for s in soups]
        if not soups:
            return cls.empty()
        names: list[str] = []
        object_index = []
        scales, falloffs = [], []
        for s in soups:
            object_index.append(s.object_index + len(names))
            names.extend(s.object_names)
            scales.append(np.ones(len(s.object_names)) if s.object_scales is None else s.object_scales)
            falloffs.append(np.zeros(len(s.object_names), np.int8) if s.object_falloffs is None
                            else s.object_falloffs)
        return cls(
            np.concatenate([s.positions for s in soups]),
            np.concatenate([s.normals for s in soups]),
            np.concatenate(object_index),
            np.concatenate([s.material_index for s in soups]),
            np.concatenate([s.two_sided for s in soups]),
            np.concatenate([s.casts for s in soups]),
            np.concatenate([s.receives for s in soups]),
            names,
            np.concatenate([s.valid for s in soups]),
            np.concatenate(scales) if scales else None,
            np.concatenate(falloffs) if falloffs else None,
            None if all(s.alpha is None for s in soups) else
            TriangleAlpha.concatenate([(s.alpha, len(s)) for s in soups]).with_seeds(
                np.arange(sum(len(s) for s in soups))),
            [w for s in soups for w in s.warnings],
        )

    @classmethod
    def from_positions(cls, positions, two_sided=True, normals=None, names=("mesh",)) -> "TriangleSoup":
        """A soup of one object with flat normals: for tests and tools."""
        positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3, 3)
        n = len(positions)
        if normals is None:
            normals = np.repeat(face_normals(positions)[:, None, :], 3, axis=1)
        return cls(positions, normals, np.zeros(n), np.zeros(n), np.full(n, two_sided),
                   np.ones(n), np.ones(n), list(names))


def steps_of(codes: np.ndarray | None, falloff: str) -> np.ndarray | None:
    """(k,) bool whether each falloff code (``OBJECT_FALLOFFS``) means step in a bake of
    ``falloff``; None for None or where every one is the bake's."""
    if codes is None:
        return None
    steps = (codes == 2) | ((codes == 0) & (falloff == "step"))
    return None if np.all(steps == (falloff == "step")) else steps


def face_cross(p: np.ndarray) -> list:
    """The three coordinates, each (n,), of (p1 − p0) × (p2 − p0) for triangles p (n, 3, 3): written
    out per coordinate, arrays of length n (np.cross is several times slower on (n, 3), and numpy's
    loops over an (n, 3) array run 3 elements at a time)."""
    u = [p[:, 1, i] - p[:, 0, i] for i in range(3)]
    v = [p[:, 2, i] - p[:, 0, i] for i in range(3)]
    return [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]


def face_normals(positions: np.ndarray) -> np.ndarray:
    """Unit face normals by the right-hand rule; (0, 0, 1) where the area is zero.

    positions : (n, 3, 3) float
    returns   : (n, 3) float64
    """
    p = np.asarray(positions, dtype=np.float64)
    c = np.stack(face_cross(p), axis=1)
    length = np.sqrt(np.einsum("ij,ij->i", c, c))
    ok = length > 0
    safe = np.where(ok, length, 1.0)
    out = np.empty_like(c)
    for i in range(3):
        out[:, i] = np.where(ok, c[:, i] / safe, 1.0 if i == 2 else 0.0)
    return out


def valid_triangles(positions: np.ndarray) -> np.ndarray:
    """(n,) bool: all corners finite and the area non-zero relative to the longest edge."""
    from .tolerance import TOL

    p = np.asarray(positions, dtype=np.float64)
    finite = np.isfinite(p).all(axis=(1, 2))
    with np.errstate(invalid="ignore", over="ignore"):
        e = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 1], p[:, 0] - p[:, 2]], axis=1)
        longest2 = (e * e).sum(axis=2).max(axis=1)
        area2 = np.linalg.norm(np.cross(e[:, 0], -e[:, 2]), axis=1)
        ok = area2 > TOL.degenerate_area_rel * longest2
    return finite & np.nan_to_num(ok, nan=False).astype(bool) & (longest2 > 0)


@dataclass(frozen=True)
class CameraParams:
    """Blender's camera model, as plain numbers.

    world_from_camera : (4, 4) float64  the camera object's world matrix (scale is removed)
    projection : 'PERSP' or 'ORTHO'
    Lengths in millimetres for the lens and sensor, scene units elsewhere. ``width``/``height``
    are the final pixel size (resolution times percentage).
    """

    world_from_camera: np.ndarray
    projection: str = "PERSP"
    lens: float = 50.0
    sensor_width: float = 36.0
    sensor_height: float = 24.0
    sensor_fit: str = "AUTO"
    shift_x: float = 0.0
    shift_y: float = 0.0
    ortho_scale: float = 6.0
    clip_start: float = 0.1
    clip_end: float = 1000.0
    width: int = 320
    height: int = 180
    pixel_aspect_x: float = 1.0
    pixel_aspect_y: float = 1.0


def dropped(soup: TriangleSoup) -> tuple[int, list]:
    """(count, warnings): the triangles left out for non-finite corners (a NaN or infinite vertex
    or transform), with one sentence per object that has any; zero-area triangles are dropped as
    well but are a normal part of meshes and not reported."""
    bad = ~np.isfinite(soup.positions).all(axis=(1, 2))
    if not bad.any():
        return 0, []
    names = soup.object_names
    counts = np.bincount(soup.object_index[bad], minlength=len(names))
    warnings = [f"{int(c)} triangle{'s' if c > 1 else ''} of {names[i]!r} have non-finite corners (a NaN or "
                "infinite vertex or transform) and are left out" for i, c in enumerate(counts) if c]
    return int(bad.sum()), warnings
