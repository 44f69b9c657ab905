"""Alpha-masked occluders: a leaf card or a fence occludes only where its material is opaque.

bpy cannot be imported here. Cycles treats a material's alpha as transparency: a ray through a
surface of alpha α goes on with weight 1 − α (its AO pass does so once the transparent bounce limit
allows it, blender/cycles_ao.py). The union rule's rays (``raymask``) do the same without noise:
a ray that meets an alpha-masked triangle is blocked where α at the hit point exceeds ξ, a hash of
(the triangle's seed, the ray) in [0, 1). Deterministic (same bits every run and path), independent
between triangles (two layers pass (1 − α₁)(1 − α₂) of the rays on average, as Cycles' do), and
stratified over the rays (``thresholds``), so a triangle blocks close to α of the rays it meets. Its analytic term is scaled by that fraction
(blocked / met; α at its centroid where it meets no ray, ``scaled_occlusion``), so a card of alpha α
everywhere occludes α times what an opaque card does and the rule's U/B counts the blocked rays.

Alpha at a point: ``factor`` times the image's alpha at the point's UV (bilinear between texel
centres, or the nearest texel; outside [0, 1) as the image's extension says), then with a ``clip``
threshold t ≥ 0: 1 above t, else 0. A constant alpha is ``image`` −1.

Arrays: ``TriangleAlpha.uv`` (n, 3, 2) float32 corner UVs, ``image`` (n,) int32 into ``images``,
``factor`` (n,) float32, ``clip`` (n,) float32 (−1: fractional); ``AlphaImage.pixels`` (h, w)
float32, row 0 at v = 0 (Blender's order). Records for the GPU (``records``): (k, 3, 4) float32
per occluder: (u0, v0, u1, v1), (u2, v2, image, factor), (clip, seed, 0, 0).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

EXTENSIONS = ("REPEAT", "EXTEND", "CLIP", "MIRROR")
TEXEL_WIDTH = 4096          # the texel table's width (a 2D R32F texture)
SEED_RANGE = 1 << 24        # seeds are exact in a float32
# every image's texels together: the texel table is 2048 texels wide and GL textures are at most
# 16384 tall (128 MB of float32); images are shrunk to fit (``fit_images``)
IMAGE_TEXELS_MAX = 2048 * 16384
IMAGE_SIDE_MAX = 2048       # an image's longer side; a larger one is box-filtered down (``shrunk``)
SEE_THROUGH = 0.5           # the camera's G-buffer sees through a surface where its alpha is at most this
ALPHA_NEEDS_UNION = ("alpha-masked occluders need the union rule (--compensation union); "
                     "this bake treats them as opaque")


@dataclass(frozen=True)
class AlphaImage:
    """One image's alpha: pixels (h, w) float32, row 0 at v = 0; Closest or bilinear; extension."""

    pixels: np.ndarray
    nearest: bool = False
    extension: str = "REPEAT"


@dataclass
class TriangleAlpha:
    """The alpha of each triangle of a soup (module doc); rows with image −1 and factor 1 (and no
    clip below it) are opaque."""

    uv: np.ndarray
    image: np.ndarray
    factor: np.ndarray
    clip: np.ndarray
    images: list = field(default_factory=list)
    seed: np.ndarray | None = None
    """(n,) int64 each row's ξ seed: the soup row it comes from (None: its own row)"""

    def __post_init__(self):
        n = len(self.image)
        self.uv = np.asarray(self.uv, dtype=np.float32).reshape(n, 3, 2)
        self.image = np.asarray(self.image, dtype=np.int32).reshape(n)
        self.factor = np.asarray(self.factor, dtype=np.float32).reshape(n)
        self.clip = np.asarray(self.clip, dtype=np.float32).reshape(n)
        self.seed = np.arange(n, dtype=np.int64) if self.seed is None else \
            np.asarray(self.seed, dtype=np.int64).reshape(n)

    def __len__(self) -> int:
        return len(self.image)

    @classmethod
    def opaque(cls, n: int) -> "TriangleAlpha":
        return cls(np.zeros((n, 3, 2)), np.full(n, -1), np.ones(n), np.full(n, -1.0))

    def take(self, rows, bary: np.ndarray | None = None) -> "TriangleAlpha":
        """The rows ``rows`` (their seeds kept); with ``bary`` (k, 3, 3), pieces of them whose
        corners are at those barycentric coordinates of their parents' (UVs interpolated)."""
        uv = self.uv[rows]
        if bary is not None:
            uv = np.einsum("kij,kjx->kix", bary, uv.astype(np.float64))
        return TriangleAlpha(uv, self.image[rows], self.factor[rows], self.clip[rows], self.images,
                             self.seed[rows])

    def take_with_pieces(self, rows, parents, bary: np.ndarray) -> "TriangleAlpha":
        """The rows ``rows``, then pieces of the rows ``parents`` whose corners are at the
        barycentric coordinates ``bary`` (k, 3, 3) of theirs (``take``): one table, one image list."""
        whole, pieces = self.take(rows), self.take(parents, bary)
        return TriangleAlpha(np.concatenate([whole.uv, pieces.uv]), np.concatenate([whole.image, pieces.image]),
                             np.concatenate([whole.factor, pieces.factor]), np.concatenate([whole.clip, pieces.clip]),
                             self.images, np.concatenate([whole.seed, pieces.seed]))

    def with_seeds(self, seed: np.ndarray) -> "TriangleAlpha":
        return TriangleAlpha(self.uv, self.image, self.factor, self.clip, self.images, seed)

    @property
    def any_masked(self) -> bool:
        return bool(self.masked.any())

    @property
    def masked(self) -> np.ndarray:
        """(n,) bool: the triangles whose alpha is not 1 everywhere (a constant's clip applied)."""
        return (self.image >= 0) | (self._constant < 1.0)

    @property
    def _constant(self) -> np.ndarray:
        """(n,) float32 the factor through the clip: the alpha of the rows without an image."""
        return np.where(self.clip >= 0.0, (self.factor > self.clip).astype(np.float32), self.factor)

    @property
    def transparent(self) -> np.ndarray:
        """(n,) bool: alpha 0 everywhere (a factor 0, or a constant 0 after its clip): the triangle
        occludes nothing."""
        return (self.factor <= 0.0) | ((self.image < 0) & (self._constant <= 0.0))

    def digest_parts(self) -> tuple:
        return (self.uv, self.image, self.factor, self.clip,
                *[np.asarray([i.nearest, EXTENSIONS.index(i.extension)]) for i in self.images],
                *[i.pixels for i in self.images])

    @classmethod
    def concatenate(cls, parts: list) -> "TriangleAlpha":
        """One table of several (each (TriangleAlpha or None, rows)), images renumbered, seeds kept
        (pieces keep their parents'; a soup of several renumbers them, ``with_seeds``)."""
        images, out = [], []
        for alpha, n in parts:
            a = cls.opaque(n) if alpha is None else alpha
            out.append(TriangleAlpha(a.uv, np.where(a.image >= 0, a.image + len(images), -1), a.factor, a.clip,
                                     seed=a.seed))
            images.extend(a.images)
        return cls(np.concatenate([a.uv for a in out]), np.concatenate([a.image for a in out]),
                   np.concatenate([a.factor for a in out]), np.concatenate([a.clip for a in out]), images,
                   np.concatenate([a.seed for a in out]))


def record_rows(masked: np.ndarray) -> np.ndarray:
    """(n,) float32 each row's index among the masked ones (its record, ``records``), −1 if opaque."""
    return np.where(masked, np.cumsum(masked) - 1, -1).astype(np.float32)


def view_tables(alpha: TriangleAlpha | None, rows: np.ndarray):
    """(uv (n, 3, 2) float32, record row (n,) float32 (−1: opaque), records (m, 3, 4), the images'
    ``image_table``) of the soup rows ``rows`` for a camera's G-buffer; None where every one is opaque."""
    if alpha is None:
        return None
    part = alpha.take(rows)
    masked = part.masked
    if not masked.any():
        return None
    return part.uv, record_rows(masked), records(part, np.nonzero(masked)[0]), image_table(part.images)


def barycentric(parents: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(k, c, 3) float64 barycentric coordinates of points (k, c, 3) on the planes of the triangles
    parents (k, 3, 3) (pieces of them: their UVs follow as ``take(rows, bary)``)."""
    p = np.asarray(parents, np.float64)
    q = np.asarray(points, np.float64)
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    d = q - p[:, None, 0]
    g = np.stack([np.einsum("ki,ki->k", e1, e1), np.einsum("ki,ki->k", e1, e2),
                  np.einsum("ki,ki->k", e2, e2)], axis=1)
    r1, r2 = np.einsum("kci,ki->kc", d, e1), np.einsum("kci,ki->kc", d, e2)
    det = g[:, 0] * g[:, 2] - g[:, 1] ** 2
    det = np.where(det != 0.0, det, 1.0)[:, None]
    b1 = (g[:, 2, None] * r1 - g[:, 1, None] * r2) / det
    b2 = (g[:, 0, None] * r2 - g[:, 1, None] * r1) / det
    return np.stack([1.0 - b1 - b2, b1, b2], axis=2)


def records(alpha: TriangleAlpha, rows: np.ndarray) -> np.ndarray:
    """(k, 3, 4) float32 GPU records of the rows ``rows`` (the seed picks each triangle's ξ: pieces
    of one triangle share it)."""
    rows = np.asarray(rows)
    seeds = alpha.seed[rows]
    out = np.zeros((len(rows), 3, 4), np.float32)
    out[:, 0] = alpha.uv[rows][:, :2].reshape(-1, 4)
    out[:, 1, :2] = alpha.uv[rows][:, 2]
    out[:, 1, 2] = alpha.image[rows]
    out[:, 1, 3] = alpha.factor[rows]
    out[:, 2, 0] = alpha.clip[rows]
    out[:, 2, 1] = np.asarray(seeds, np.int64) % SEED_RANGE
    return out


def shrunk(pixels: np.ndarray, side: int = IMAGE_SIDE_MAX) -> np.ndarray:
    """(h', w') float32 alpha of at most ``side`` texels a side: the mean of each f × f block (f the
    smallest integer that fits; the edges padded with their last texels), so the image's coverage
    is kept; the image itself where it fits."""
    pixels = np.asarray(pixels, np.float32)
    h, w = pixels.shape
    f = -(-max(h, w) // side)
    if f <= 1:
        return pixels
    padded = np.pad(pixels, ((0, -h % f), (0, -w % f)), mode="edge")
    return padded.reshape(padded.shape[0] // f, f, padded.shape[1] // f, f).mean(axis=(1, 3), dtype=np.float64) \
        .astype(np.float32)


def fit_images(images: list) -> list:
    """The images, each at most IMAGE_SIDE_MAX a side and together at most IMAGE_TEXELS_MAX texels
    (the largest halved again until they fit)."""
    out = [AlphaImage(shrunk(i.pixels), i.nearest, i.extension) for i in images]
    while sum(i.pixels.size for i in out) > IMAGE_TEXELS_MAX:
        k = max(range(len(out)), key=lambda j: out[j].pixels.size)
        out[k] = AlphaImage(shrunk(out[k].pixels, max(out[k].pixels.shape) // 2), out[k].nearest, out[k].extension)
    return out


def image_table(images: list) -> tuple[np.ndarray, np.ndarray]:
    """(texels (m,) float32 every image's pixels row after row, table (i, 4) float32 per image:
    (first texel, width, height, nearest + 2 · extension code)) for the GPU; the images as
    ``fit_images`` leaves them (extraction fits them already)."""
    images = fit_images(images)
    table = np.zeros((max(1, len(images)), 4), np.float32)
    texels, first = [], 0
    for i, img in enumerate(images):
        h, w = img.pixels.shape
        table[i] = (first, w, h, float(img.nearest) + 2.0 * EXTENSIONS.index(img.extension))
        texels.append(np.asarray(img.pixels, np.float32).reshape(-1))
        first += h * w
    return (np.concatenate(texels) if texels else np.zeros(1, np.float32)), table


def pcg(v: np.ndarray) -> np.ndarray:
    """The PCG hash of uint32 values (aov_alpha.glsl's aov_pcg), wrapping as uint32."""
    v = np.asarray(v, dtype=np.uint64) & 0xFFFFFFFF
    state = (v * 747796405 + 2891336453) & 0xFFFFFFFF
    word = (((state >> ((state >> 28) + 4)) ^ state) * 277803737) & 0xFFFFFFFF
    return ((word >> 22) ^ word) & 0xFFFFFFFF


def _reversed_base3(j: np.ndarray) -> np.ndarray:
    """The base-3 digits of j < 729 reversed, as an integer < 729 (the radical inverse times 729)."""
    j = np.asarray(j, np.int64)
    r = np.zeros_like(j)
    for _ in range(6):
        r = 3 * r + j % 3
        j = j // 3
    return r


def thresholds(seeds: np.ndarray, rays: int) -> np.ndarray:
    """(k, rays) float64 ξ in [0, 1) of each seed (k,) and ray: base-3 radical inverses (stratified,
    and independent of the rays' base-2 lengths) of the ray indices XORed with the seed's hash,
    shifted by the hash (Cranley–Patterson), in units of 2⁻²² so that float32 holds them exactly.
    Over random caps of the rays (a card seen from a receiver) the blocked share of a lone surface
    is off α by 0.036 RMS and two layers' union off 1 − (1 − α)² by 0.045 (independent hashes:
    0.053 and 0.048; the shift alone 0.029 and 0.10: layers would correlate)."""
    h = pcg(np.asarray(seeds, np.int64) % SEED_RANGE).astype(np.int64)
    shift = h >> 10
    base = (_reversed_base3(np.arange(rays)[None, :] ^ (h[:, None] & 255)) << 22) // 729
    return ((base + shift[:, None]) & ((1 << 22) - 1)).astype(np.float64) / float(1 << 22)


def _texel(i: np.ndarray, size: np.ndarray, ext: np.ndarray):
    """(index, inside) of texel i along an axis of ``size`` texels by extension code ``ext``."""
    wrap = np.mod(i, size)
    period = np.mod(i, 2 * size)
    mirror = np.where(period < size, period, 2 * size - 1 - period)
    clamp = np.clip(i, 0, size - 1)
    index = np.select([ext == 0, ext == 1, ext == 2], [wrap, clamp, clamp], mirror)
    inside = (ext != 2) | ((i >= 0) & (i < size))
    return index, inside


def image_alpha(texels: np.ndarray, table: np.ndarray, image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(...) float64 alpha of images ``image`` (...) int at ``uv`` (..., 2) (aov_alpha.glsl's
    aov_image_alpha in float64)."""
    rec = table[np.clip(image, 0, len(table) - 1)].astype(np.float64)
    first, w, h, mode = rec[..., 0], rec[..., 1], rec[..., 2], rec[..., 3]
    nearest, ext = np.mod(mode, 2.0) > 0.5, np.floor(mode / 2.0 + 0.25)
    x = np.where(nearest, uv[..., 0] * w, uv[..., 0] * w - 0.5)
    y = np.where(nearest, uv[..., 1] * h, uv[..., 1] * h - 0.5)
    x0, y0 = np.floor(x), np.floor(y)
    fx = np.where(nearest, 0.0, x - x0)
    fy = np.where(nearest, 0.0, y - y0)

    def fetch(ix, iy):
        cx, okx = _texel(ix, w, ext)
        cy, oky = _texel(iy, h, ext)
        at = (first + cy * w + cx).astype(np.int64)
        return np.where(okx & oky, texels[np.clip(at, 0, len(texels) - 1)], 0.0)

    top = fetch(x0, y0) * (1 - fx) + fetch(x0 + 1, y0) * fx
    bottom = fetch(x0, y0 + 1) * (1 - fx) + fetch(x0 + 1, y0 + 1) * fx
    return top * (1 - fy) + bottom * fy


def alpha_at(rec: np.ndarray, texels: np.ndarray, table: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """(k, r) float64 alpha of the occluders' records rec (k, 3, 4) at barycentric coordinates lam
    (k, r, 3) (aov_alpha.glsl's aov_alpha_at)."""
    rec = rec.astype(np.float64)
    uvs = np.stack([rec[:, 0, :2], rec[:, 0, 2:], rec[:, 1, :2]], axis=1)     # (k, 3, 2)
    uv = np.einsum("krc,kcd->krd", lam, uvs)
    image = np.broadcast_to(rec[:, 1, 2][:, None], uv.shape[:2]).astype(np.int64)
    a = np.where(image >= 0, image_alpha(texels, table, image, uv), 1.0) * rec[:, 1, 3][:, None]
    clip = rec[:, 2, 0][:, None]
    return np.where(clip >= 0.0, (a > clip).astype(np.float64), a)


def centroid_alpha(rec: np.ndarray, texels: np.ndarray, table: np.ndarray) -> np.ndarray:
    """(k,) float64 alpha at each occluder's centroid (its weight where it meets no ray)."""
    return alpha_at(rec, texels, table, np.full((len(rec), 1, 3), 1.0 / 3.0))[:, 0]


def scaled_occlusion(value: np.ndarray, met: np.ndarray, blocked: np.ndarray, centroid: np.ndarray) -> np.ndarray:
    """An alpha-masked occluder's analytic occlusion times the fraction of the rays it meets that
    it blocks (its centroid's alpha where it meets none): aov_alpha.glsl's aov_alpha_scale."""
    met = np.asarray(met, np.float64)
    return value * np.where(met > 0, np.asarray(blocked, np.float64) / np.maximum(met, 1.0), centroid)
