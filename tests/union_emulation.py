"""The float64 emulation of the union camera pass for occluders that differ triangle by triangle
(levels of detail's shells, objects' distance scales and falloffs): at each covered pixel, the
kernel and the ray masks of every casting triangle (no culling, no prisms) in its own units, shell
and falloff, combined by raymask."""
import numpy as np

from aov_addon.core import camera as camera_model
from aov_addon.core import kernel, raymask


def emulate(result, cam, tris, two_sided, delta, reach=None, falloff=None, inner=None, outer=None,
            combine_as="linear"):
    """(H, W) accessibility. tris (k, 3, 3) camera space; two_sided (k,); reach (k,) each one's
    distance in scene units (None: δ); falloff (k,) str (None: linear); inner, outer (k,) its
    shell in units of its reach (None: all of it); combine_as: the falloff raymask combines with."""
    k = len(tris)
    reach = np.full(k, float(delta)) if reach is None else np.asarray(reach, np.float64)
    falloff = np.full(k, "linear") if falloff is None else np.asarray(falloff)
    inner = np.zeros(k) if inner is None else np.asarray(inner, np.float64)
    outer = np.ones(k) if outer is None else np.asarray(outer, np.float64)
    keys = sorted(set(zip(falloff.tolist(), inner.tolist(), outer.tolist())))
    rot = camera_model.normalized_world_from_camera(cam)[:3, :3]
    tris = np.asarray(tris, np.float64)
    out = np.ones(result.coverage.shape)
    for y, x in zip(*np.nonzero(result.coverage)):
        rx, rn = result.position[y, x].astype(np.float64), result.normal[y, x].astype(np.float64)
        p = (tris - rx) / reach[:, None, None]
        coplanar = kernel.coplanar_threshold(np.linalg.norm(rx), reach)
        values, masks = [], []
        for f, a, b in keys:
            rows = (falloff == f) & (inner == a) & (outer == b)
            nn = np.broadcast_to(rn, (int(rows.sum()), 3))
            v = kernel.shell_occlusion(p[rows], nn, two_sided[rows], f, coplanar[rows], a, b)
            live = v > 0
            values.append(v[live])
            masks.append(raymask.polygon_masks(p[rows][live], nn[live], f, to_world=rot, shell=(a, b)))
        out[y, x] = 1 - min(1.0, raymask.union_occlusion(np.concatenate(values), np.concatenate(masks),
                                                          combine_as))
    return out
