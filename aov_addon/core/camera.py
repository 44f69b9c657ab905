"""Blender's camera model (perspective and orthographic, sensor fit, shift, clip range) in numpy.

bpy cannot be imported here. Follows ``BKE_camera_params_compute_viewplane``: the same numbers give
the same view plane as Blender's ``Object.calc_matrix_camera``.
"""
from __future__ import annotations

import numpy as np

from .soup import CameraParams


def resolved_sensor_fit(cam: CameraParams) -> str:
    if cam.sensor_fit != "AUTO":
        return cam.sensor_fit
    aspx = cam.pixel_aspect_x * cam.width
    aspy = cam.pixel_aspect_y * cam.height
    return "HORIZONTAL" if aspx >= aspy else "VERTICAL"


def view_plane(cam: CameraParams) -> tuple[float, float, float, float]:
    """(left, right, bottom, top) of the view plane at distance clip_start (perspective) or of the
    orthographic box, in camera units."""
    fit = resolved_sensor_fit(cam)
    ycor = cam.pixel_aspect_y / cam.pixel_aspect_x
    winx, winy = float(cam.width), float(cam.height)
    if cam.projection == "ORTHO":
        pixsize = cam.ortho_scale
    else:
        sensor = cam.sensor_height if cam.sensor_fit == "VERTICAL" else cam.sensor_width
        pixsize = sensor * cam.clip_start / cam.lens
    viewfac = winx if fit == "HORIZONTAL" else ycor * winy
    pixsize /= viewfac
    dx = cam.shift_x * viewfac
    dy = cam.shift_y * viewfac
    left, right = -0.5 * winx + dx, 0.5 * winx + dx
    bottom, top = -0.5 * ycor * winy + dy, 0.5 * ycor * winy + dy
    return left * pixsize, right * pixsize, bottom * pixsize, top * pixsize


def projection_matrix(cam: CameraParams, near: float | None = None, far: float | None = None) -> np.ndarray:
    """(4, 4) float64 OpenGL clip-from-camera matrix (camera looks down −Z)."""
    n = cam.clip_start if near is None else near
    f = cam.clip_end if far is None else far
    l, r, b, t = view_plane(cam)
    m = np.zeros((4, 4))
    if cam.projection == "ORTHO":
        m[0, 0] = 2.0 / (r - l)
        m[1, 1] = 2.0 / (t - b)
        m[0, 3] = -(r + l) / (r - l)
        m[1, 3] = -(t + b) / (t - b)
        m[2, 2] = -2.0 / (f - n)
        m[2, 3] = -(f + n) / (f - n)
        m[3, 3] = 1.0
    else:
        # the view plane was computed at distance clip_start; rescale it to the near plane used
        s = n / cam.clip_start
        l, r, b, t = l * s, r * s, b * s, t * s
        m[0, 0] = 2.0 * n / (r - l)
        m[1, 1] = 2.0 * n / (t - b)
        m[0, 2] = (r + l) / (r - l)
        m[1, 2] = (t + b) / (t - b)
        m[2, 2] = -(f + n) / (f - n)
        m[2, 3] = -2.0 * f * n / (f - n)
        m[3, 2] = -1.0
    return m


def normalized_world_from_camera(cam: CameraParams) -> np.ndarray:
    """(4, 4) float64 rigid camera matrix (Blender normalizes the camera's axes for the view)."""
    m = np.array(cam.world_from_camera, dtype=np.float64).copy()
    for i in range(3):
        length = np.linalg.norm(m[:3, i])
        if length > 0:
            m[:3, i] /= length
    return m


def camera_from_world(cam: CameraParams) -> np.ndarray:
    """(4, 4) float64 inverse of the rigid camera matrix."""
    m = normalized_world_from_camera(cam)
    r = m[:3, :3]
    out = np.eye(4)
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ m[:3, 3]
    return out


def frustum_planes(cam: CameraParams) -> np.ndarray:
    """(6, 4) float64 planes (a, b, c, d) in camera space, a·x + b·y + c·z + d ≥ 0 inside.

    Extracted from the projection matrix (Gribb–Hartmann), normalized so d is a distance.
    """
    p = projection_matrix(cam)
    rows = [p[3] + p[0], p[3] - p[0], p[3] + p[1], p[3] - p[1], p[3] + p[2], p[3] - p[2]]
    planes = np.array(rows)
    planes /= np.linalg.norm(planes[:, :3], axis=1, keepdims=True)
    return planes
