"""The data of the viewport preview's ``gpu``-module path (``blender/gpu_preview.py`` draws it).

bpy cannot be imported here. Everything the GPU needs for one view, as plain arrays: the G-buffer's
vertices (camera space, as the camera pass), the occluder triangles packed for vertex pulling
(``TRIANGLES_PER_ROW`` triangles of 3 RGBA32F texels per row: a.xyz + two-sided, b.xyz, c.xyz),
sorted by object so that each compensation group is one range of instances (its prisms that may
contain the eye or reach the near plane last: they are drawn by their exit faces, the others by
their entry faces, as the camera pass does with depth clamp), and the projection:
the region's own window matrix with its depth row replaced so that no prism face is lost to the
far plane (Blender's gpu module has no depth clamp). Perspective: the far plane at infinity
(depth 1 − near/distance); orthographic: the clip range widened by 3·reach on both sides (an
occluder within δ of the frustum plus its prism's reach). The G-buffer and the prisms share that
matrix, so the depth test between them is exact wherever the view's own one was.

Shader sources come from ``shader_source`` (the same files as the moderngl pass, their interface
declarations split off for Blender's ``GPUShaderCreateInfo``).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from . import precision, shader_source
from .kernel_program import kernel_defines, node_arrays, resolve_defines
from .prisms import BOX_INDICES, occluder_arrays, prism_reach, prisms_containing_eye
from .settings import BakeSettings
from .soup import CameraParams, TriangleSoup
from .view import cull_for_camera, to_camera_space
from .viewport import camera_from_matrices

TRIANGLES_PER_ROW = 1024

# the 12 triangles of a prism's box (``prisms.BOX_INDICES``) as the index tuples of a gpu batch
BOX_TRIANGLES = [tuple(t) for t in BOX_INDICES.reshape(-1, 3).tolist()]


SCALES_UNSUPPORTED = ("objects with a Distance Scale of their own need each prism's reach, which this "
                      "path's prisms (one reach per draw) do not have; previewing on the standalone GL context")


def supported(settings: BakeSettings) -> str:
    """'' when the gpu path can run these settings, else why not (the moderngl path runs them).
    Every rule runs (split: the occluders are bisected on the CPU, as for the bake; quadrature: its
    nodes are push-constant arrays, ``kernel_arrays``). The union compensation ORs ray masks with
    image atomics, which this path's draws do not: its previews run the camera pass instead (on
    the standalone GL worker, or on the gpu module through ``blender.gpu_gl``, which has them on
    the OpenGL backend)."""
    if settings.compensation == "union":
        return ("the Union overlap ORs ray masks with image atomics, which this preview path does not "
                "draw; previewing with the camera pass on the standalone GL context")
    return ""


def kernel_arrays(settings: BakeSettings) -> dict:
    """{uniform name: float32 values} of the kernel's arrays (the quadrature rule's Gauss–Legendre
    nodes and weights on [0, 1], ``kernel_program.node_arrays``); {} for others."""
    if not (settings.rule == "quadrature" and settings.falloff == "linear"):
        return {}
    return node_arrays(settings)


def near_plane_radius(window_matrix) -> float:
    """The distance from a perspective eye to the corners of its near-plane rectangle (0 for an
    orthographic view): a prism farther than that from the eye is not cut by the near plane."""
    p = np.array(window_matrix, dtype=np.float64).reshape(4, 4)
    if abs(p[3, 3] - 1.0) < 1e-6 and abs(p[3, 2]) < 1e-6:
        return 0.0
    near = p[2, 3] / (p[2, 2] - 1.0)
    x = near * (1.0 + abs(p[0, 2])) / abs(p[0, 0])
    y = near * (1.0 + abs(p[1, 2])) / abs(p[1, 1])
    return float(np.sqrt(x * x + y * y + near * near))


def preview_projection(window_matrix, reach: float) -> np.ndarray:
    """(4, 4) float64: ``window_matrix`` (row-major) with the far plane at infinity (perspective)
    or the clip range widened by 3·reach (orthographic); x and y rows untouched."""
    p = np.array(window_matrix, dtype=np.float64).reshape(4, 4).copy()
    ortho = abs(p[3, 3] - 1.0) < 1e-6 and abs(p[3, 2]) < 1e-6
    if ortho:
        near = (p[2, 3] + 1.0) / p[2, 2] - 3.0 * reach
        far = (p[2, 3] - 1.0) / p[2, 2] + 3.0 * reach
        p[2, 2] = -2.0 / (far - near)
        p[2, 3] = -(far + near) / (far - near)
    else:
        near = p[2, 3] / (p[2, 2] - 1.0)
        p[2, 2] = -1.0
        p[2, 3] = -2.0 * near
    return p


@dataclasses.dataclass
class GpuFrame:
    """One view's arrays. gbuffer_* : (m, 3) float32 per vertex (m = 3 × drawn triangles), receives
    (m,); triangles : (rows, 3 · TRIANGLES_PER_ROW, 4) float32; groups : [(first, entry, exit)], one
    per compensation group: instances first … first + entry − 1 are drawn by their entry faces
    (culling back faces, depth test ≤), the next ``exit`` ones by their exit faces (culling front
    faces, depth test ≥); projection : (4, 4) float32 row-major."""

    width: int
    height: int
    gbuffer_position: np.ndarray
    gbuffer_normal: np.ndarray
    gbuffer_face_normal: np.ndarray
    gbuffer_receives: np.ndarray
    triangles: np.ndarray
    groups: list
    projection: np.ndarray
    camera: CameraParams
    prisms: int


def prepare(soup: TriangleSoup, view_matrix, window_matrix, width: int, height: int,
            settings: BakeSettings, clip_end: float | None = None) -> GpuFrame:
    """The arrays of the view with these matrices (row-major 4×4) at width × height pixels."""
    cam = camera_from_matrices(view_matrix, window_matrix, width, height, clip_end=clip_end)
    view = to_camera_space(precision.cut_soup(soup, settings.delta, precision.from_camera(cam, settings.delta)), cam)
    drawn, occluders = cull_for_camera(view, cam, settings.delta)
    d = np.nonzero(drawn)[0]
    position = view.positions[d].reshape(-1, 3)
    normal = view.normals[d].reshape(-1, 3)
    face = np.repeat(view.face_normals[d], 3, axis=0)
    receives = np.repeat(view.receives[d].astype(np.float32), 3)

    positions, two_sided, objects, _ = occluder_arrays(view, occluders, settings)
    reach = prism_reach(settings)
    exit_faces = prisms_containing_eye(positions, reach, cam.projection, two_sided,
                                        widen=near_plane_radius(window_matrix))
    if settings.compensation != "objects":
        objects = np.zeros(len(positions), np.int64)
    sort = np.lexsort((exit_faces, objects))
    exit_faces, objects = exit_faces[sort], objects[sort]
    k = len(sort)
    rows = max(1, -(-k // TRIANGLES_PER_ROW))
    packed = np.zeros((rows * TRIANGLES_PER_ROW, 3, 4), dtype=np.float32)
    packed[:k, :, :3] = positions[sort]
    packed[:k, 0, 3] = two_sided[sort]
    groups = []
    if k:
        starts = np.concatenate([[0], np.nonzero(np.diff(objects))[0] + 1])
        for start, end in zip(starts, np.concatenate([starts[1:], [k]])):
            exits = int(exit_faces[start:end].sum())
            groups.append((int(start), int(end - start) - exits, exits))
    return GpuFrame(int(width), int(height), np.ascontiguousarray(position, np.float32),
                    np.ascontiguousarray(normal, np.float32), np.ascontiguousarray(face, np.float32),
                    receives, packed.reshape(rows, 3 * TRIANGLES_PER_ROW, 4), groups,
                    preview_projection(window_matrix, reach).astype(np.float32), cam, k)


def shader_sources(settings: BakeSettings) -> dict:
    """{name: (vertex source, fragment source)} of the gpu path's programs, #version-free."""
    kernel = kernel_defines(settings)
    prism_defines = {**kernel, "AOV_TRIANGLES_PER_ROW": TRIANGLES_PER_ROW}
    return {
        "gbuffer": (shader_source.load("gbuffer.vert", version=None),
                    shader_source.load("gbuffer.frag", version=None)),
        "prism": (shader_source.load("gpu_prism.vert", prism_defines, version=None),
                  shader_source.load("prism.frag", prism_defines, version=None)),
        "resolve": (shader_source.load("fullscreen.vert", version=None),
                    shader_source.load("resolve.frag", resolve_defines(settings), version=None)),
        "upsample": (shader_source.load("fullscreen.vert", version=None),
                     shader_source.load("upsample.frag", version=None)),
    }
