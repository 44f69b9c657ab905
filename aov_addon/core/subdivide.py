"""Longest-edge bisection of triangle soups: the "split" rule (paper's kernel on small triangles).

bpy cannot be imported here.
"""
from __future__ import annotations

import numpy as np

from .errors import GPUMemoryError

MAX_TRIANGLES = 50_000_000


def split_long_edges(positions: np.ndarray, max_edge: float) -> tuple[np.ndarray, np.ndarray]:
    """Bisect every triangle's longest edge until no edge is longer than ``max_edge``.

    positions : (n, 3, 3) float. Returns (positions (m, 3, 3) float64, parent (m,) int64) with
    the winding of each parent kept.
    """
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3, 3)
    parent = np.arange(len(p))
    done_p, done_parent = [], []
    limit2 = float(max_edge) ** 2
    while len(p):
        e = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 1], p[:, 0] - p[:, 2]], axis=1)
        l2 = np.einsum("nij,nij->ni", e, e)
        longest = np.argmax(l2, axis=1)
        big = l2[np.arange(len(p)), longest] > limit2
        done_p.append(p[~big])
        done_parent.append(parent[~big])
        p, parent, longest = p[big], parent[big], longest[big]
        if len(done_parent) and sum(len(x) for x in done_parent) + 2 * len(p) > MAX_TRIANGLES:
            raise GPUMemoryError(f"splitting to edges ≤ {max_edge} needs more than {MAX_TRIANGLES} triangles")
        # rotate corners so the longest edge is 0→1, then cut it at its midpoint
        order = (longest[:, None] + np.arange(3)) % 3
        q = np.take_along_axis(p, order[:, :, None], axis=1)
        mid = 0.5 * (q[:, 0] + q[:, 1])
        first = np.stack([q[:, 0], mid, q[:, 2]], axis=1)
        second = np.stack([mid, q[:, 1], q[:, 2]], axis=1)
        p = np.concatenate([first, second])
        parent = np.concatenate([parent, parent])
    out = np.concatenate(done_p) if done_p else np.zeros((0, 3, 3))
    out_parent = np.concatenate(done_parent) if done_parent else np.zeros(0, dtype=np.int64)
    order = np.argsort(out_parent, kind="stable")
    return out[order], out_parent[order]
