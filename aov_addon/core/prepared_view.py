"""The CPU side of a camera pass, kept for unchanged geometry and camera.

bpy cannot be imported here. ``prepare`` moves the soup into camera space, culls it to the
δ-expanded frustum and builds the prisms (``prisms.view_prisms``); the last PREPARED_KEEP results
are kept, so that bakes and frames of unchanged geometry from the same view skip it (the paper's
"precompute volumes for static geometry"), and the GPU buffers kept for a view
(``CameraPassRenderer.kept_bytes``) are found again by the identity of the view kept here.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np

from . import camera as camera_model
from . import lod, precision, quads
from .beside import beside
from .cache import BoundedCache
from .digest import digest
from .pass_options import PassOptions
from .prisms import Prisms, view_prisms
from .settings import BakeSettings
from .soup import CameraParams, TriangleSoup
from .view import ViewGeometry, cull_for_camera, depth_range, to_camera_space

# prepared views kept for unchanged geometry and camera, and the CPU memory they may hold together
PREPARED_KEEP = 2
PREPARED_MAX_BYTES = 512 << 20

_PREPARED = BoundedCache(PREPARED_KEEP, PREPARED_MAX_BYTES)


@dataclass
class PreparedView:
    """What a camera pass needs before the GPU, for one soup, camera and δ: the camera-space view,
    the masks (n,) bool of the triangles drawn into the G-buffer and of the occluders, the
    occluders' prisms, and the depth buffer's (near, far) (``view.depth_range``)."""

    view: ViewGeometry
    drawn: np.ndarray
    occluders: np.ndarray
    prisms: Prisms
    depth: tuple

    @property
    def nbytes(self) -> int:
        arrays = [self.drawn, self.occluders]
        arrays += [getattr(self.view, f) for f in ("positions", "normals", "face_normals", "two_sided",
                                                   "casts", "receives", "object_index", "source_index")]
        return int(sum(a.nbytes for a in arrays)) + self.prisms.nbytes


def soup_digest(soup: TriangleSoup) -> bytes:
    """A digest of everything in the soup the camera pass reads: a re-extracted, unchanged scene
    gives the same digest."""
    return digest(soup.positions, soup.normals, soup.valid, soup.casts, soup.receives,
                  soup.two_sided, soup.object_index,
                  np.zeros(0) if soup.object_scales is None else soup.object_scales,
                  np.zeros(0) if soup.object_falloffs is None else soup.object_falloffs,
                  *(() if soup.alpha is None else soup.alpha.digest_parts()))


def prepare(soup: TriangleSoup, cam: CameraParams, settings: BakeSettings,
            options: PassOptions = PassOptions()) -> tuple[PreparedView, bool]:
    """The CPU side of a camera pass, and whether it was reused: kept by the soup's digest, the
    camera (its matrix, projection and frustum, not its pixel count, so a sparse pass's coarse and
    fine cameras share one) and the settings. Of ``options``: frustum_culling, reuse,
    and quad_pairs (coplanar triangle pairs as one quad prism, ``quads``; the exact rule only, the
    others are studies of the paper's triangles)."""
    key = None
    quad_pairs = options.quad_pairs and settings.rule == "exact"
    soup_key = soup_digest(soup) if (options.reuse or quad_pairs) else None
    if options.reuse:
        frustum = camera_model.frustum_planes(cam) if options.frustum_culling else None
        key = (soup_key, np.asarray(cam.world_from_camera, np.float64).tobytes(),
               cam.projection, None if frustum is None else np.round(frustum, 12).tobytes(),
               float(settings.delta), settings.rule, settings.nodes, settings.compensation, quad_pairs,
               settings.lod, None if soup.object_falloffs is None else settings.falloff)
        kept = _PREPARED.get(key)
        if kept is not None:
            return kept, True
    longest = precision.longest_edges(soup.positions)   # read by the next three
    use_levels = lod.wanted(soup, settings, longest)   # decided on the scene's own triangles, before any cut
    # triangles hundreds of δ across, cut so that float32 holds them near the receivers (precision)
    cut = precision.cut_soup(soup, settings.delta, precision.from_camera(cam, settings.delta), longest)
    if cut is not soup:
        soup, soup_key, longest = cut, soup_digest(cut), None
    # the levels and the quad pairs depend on the soup alone, and are kept by its digest: the
    # levels where they run (the larger), else the pairs, are made beside the view's work, the pairs
    # then by the caller's thread meanwhile (on a finely tessellated mesh each is seconds)
    levels_work = partial(lod.levels_of, soup, settings.delta, longest) if use_levels else None
    pairs_work = partial(quads.soup_pairs, soup, soup_key) if quad_pairs else None
    side_work, own_work = (levels_work, pairs_work) if use_levels else (pairs_work, None)
    with beside(side_work) as side_job:
        view = to_camera_space(soup, cam)
        if options.frustum_culling:
            drawn, occluders = cull_for_camera(view, cam, settings.delta)
        else:
            drawn, occluders = np.ones(len(view.positions), dtype=bool), view.casts.copy()
        depth = depth_range(view, drawn, cam)
        if own_work is not None:
            own_work()
        made = None if side_job is None else side_job.result()   # raises what the work raised
    levels = made if use_levels else None
    prisms = view_prisms(soup, view, occluders, settings, cam.projection, soup_key if quad_pairs else None,
                         levels, cam)
    prepared = PreparedView(view, drawn, occluders, prisms, depth)
    if key is not None:
        _PREPARED.put(key, prepared, prepared.nbytes)
    return prepared, False


def clear_prepared() -> None:
    """Forget every kept PreparedView and the soups' quad pairs (benchmarks time cold passes)."""
    _PREPARED.clear()
    quads.clear_pairs()
    lod.clear_levels()
