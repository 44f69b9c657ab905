"""The small shared helpers of core: the bounded cache, the digest that keys it, the normal matrix,
work beside the caller's thread."""
import threading
import time

import numpy as np
import pytest

from aov_addon.core.beside import beside
from aov_addon.core.cache import BoundedCache
from aov_addon.core.digest import digest
from aov_addon.core.transform import normal_matrix


def test_bounded_cache_keeps_the_most_recent_within_its_bounds():
    cache = BoundedCache(2, max_bytes=100)
    assert cache.put("a", 1, 40) and cache.put("b", 2, 40)
    assert cache.get("a") == 1                      # "a" is now the most recently used
    assert cache.put("c", 3, 40)                    # over both bounds: "b" goes
    assert cache.get("b") is None and cache.get("a") == 1 and cache.get("c") == 3
    assert not cache.put("huge", 4, 101) and cache.get("huge") is None and len(cache) == 2
    assert cache.put("d", 5, 90) and len(cache) == 1    # the bytes bound alone drops the rest
    cache.clear()
    assert len(cache) == 0 and cache.get("d", "none") == "none"


def test_digest_covers_dtype_shape_and_contents():
    a = np.arange(6, dtype=np.float64)
    assert digest(a, (1.0, ())) == digest(a.copy(), (1.0, ()))
    assert digest(a) != digest(a.astype(np.float32))
    assert digest(a) != digest(a.reshape(2, 3))
    b = a.copy()
    b[5] = np.nextafter(b[5], 10.0)
    assert digest(a) != digest(b)
    assert digest(a[::2]) == digest(np.ascontiguousarray(a[::2])) and len(digest(a)) == 20


def test_normal_matrix_is_the_inverse_transpose_up_to_a_positive_scale():
    rng = np.random.default_rng(4)
    linear = rng.normal(size=(20, 3, 3))
    m, det = normal_matrix(linear)
    want = np.linalg.inv(linear).transpose(0, 2, 1)
    scale = m / want
    assert np.allclose(scale, np.abs(det)[:, None, None])
    assert np.allclose(det, np.linalg.det(linear))
    single, d = normal_matrix(linear[0])
    assert single.shape == (3, 3) and np.array_equal(single, m[0]) and d == det[0]
    flat, d0 = normal_matrix(np.diag([1.0, 2.0, 0.0]))     # singular: still the normal of the plane
    assert d0 == 0.0 and np.array_equal(flat @ [0.0, 0.0, 1.0], [0.0, 0.0, 2.0])


def test_extent_of_is_the_finite_points_bounding_diagonal(monkeypatch):
    """settings.extent_of against the diagonal of the finite points' box, computed directly;
    several sets, non-finite corners left out, nothing finite: 0; in pieces of 7 points the same."""
    from aov_addon.core import settings as settings_module
    from aov_addon.core.settings import extent_of
    rng = np.random.default_rng(3)
    a = rng.normal(size=(200, 3, 3)) * [1.0, 5.0, 0.1]
    a[7, 1, 2], a[9, 0, 0] = np.nan, np.inf
    b = rng.normal(size=(50, 3)) + 20.0
    pts = np.concatenate([a.reshape(-1, 3), b])
    pts = pts[np.isfinite(pts).all(axis=1)]
    want = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    assert extent_of(a, b) == want
    monkeypatch.setattr(settings_module, "EXTENT_CHUNK", 7)
    assert extent_of(a, b) == want and extent_of(a.astype(np.float32)) == extent_of(a.astype(np.float32).astype(float))
    assert extent_of(np.full((4, 3), np.nan)) == 0.0 and extent_of(np.zeros((0, 3))) == 0.0


def test_beside_runs_the_work_on_another_thread_and_waits_for_it():
    """beside: the work's value from another thread than the caller's; its error raised by
    result(); leaving the block waits for work whose value was never asked for; None: no work."""
    caller = threading.get_ident()
    with beside(lambda a, b: (threading.get_ident(), a + b), 2, 3) as job:
        worker, value = job.result()
    assert value == 5 and worker != caller
    finished = threading.Event()

    def slow():
        time.sleep(0.2)
        finished.set()
    with beside(slow):
        pass
    assert finished.is_set()
    with pytest.raises(ZeroDivisionError):
        with beside(lambda: 1 / 0) as job:
            job.result()
    with beside(None, 1) as job:
        assert job is None


def test_footprint_degrees_is_the_angle_to_the_mean_normal():
    """metrics.footprint_degrees against float64 arccos of unit vectors (a mean of two sides'
    normals, unnormalised as a Normal pass holds it), 0 where a pass holds no surface, and
    compared_pixels leaves out the pixels beyond TOL.cycles_footprint_degrees."""
    from aov_addon.core.metrics import compared_pixels, footprint_degrees
    from aov_addon.core.tolerance import TOL
    rng = np.random.default_rng(3)
    centre = rng.normal(size=(4, 5, 3))
    other = rng.normal(size=(4, 5, 3))
    mean = 0.75 * centre / np.linalg.norm(centre, axis=-1, keepdims=True) \
        + 0.25 * other / np.linalg.norm(other, axis=-1, keepdims=True)
    mean[0, 0] = 0.0                     # no surface: no angle
    mean[0, 1] = 3.0 * centre[0, 1]      # one smooth surface: none either, whatever the length
    got = footprint_degrees(centre.astype(np.float32), mean.astype(np.float32))
    u = centre / np.linalg.norm(centre, axis=-1, keepdims=True)
    v = mean / np.maximum(np.linalg.norm(mean, axis=-1, keepdims=True), 1e-300)
    want = np.degrees(np.arccos(np.clip((u * v).sum(-1), -1.0, 1.0)))
    want[0, 0] = 0.0
    assert got.dtype == np.float32 and got.shape == (4, 5)
    assert np.abs(got - want).max() < 0.05
    assert got[0, 1] < 0.05 and got[0, 0] == 0.0
    covered = np.ones((4, 5), dtype=bool)
    alpha = np.ones((4, 5))
    kept = compared_pixels(covered, alpha, got)
    np.testing.assert_array_equal(kept, got <= TOL.cycles_footprint_degrees)
    assert (~kept).sum() >= 10 and kept[0, 0] and kept[0, 1]
    np.testing.assert_array_equal(compared_pixels(covered, alpha), covered)
