"""Digests that key the in-memory caches (prepared views, gather plans, quad pairs, kept buffers).

bpy cannot be imported here. A digest covers every array's dtype, shape and bytes, and any other
value by its ``repr``: a re-extracted, unchanged scene gives the same digest, and hashing is about
100× cheaper than the work a cache saves.
"""
from __future__ import annotations

import hashlib

import numpy as np

DIGEST_BYTES = 20


def digest(*parts) -> bytes:
    """DIGEST_BYTES of SHA-256 over ``parts``: numpy arrays by dtype, shape and contents, other
    values by ``repr``."""
    h = hashlib.sha256()  # SHA extensions make it about twice as fast as blake2b here
    for part in parts:
        if isinstance(part, np.ndarray):
            a = np.ascontiguousarray(part)
            h.update(str((a.dtype, a.shape)).encode())
            h.update(a.data)
        else:
            h.update(repr(part).encode())
    return h.digest()[:DIGEST_BYTES]
