"""Work run on a second thread beside the caller's, for a bake's CPU preparation.

bpy cannot be imported here, nor touched by the work. numpy leaves the interpreter lock in its
array loops, sorts and BLAS products, so two independent parts of a preparation (a mesh's levels of
detail, the view's camera space and culling) share two cores. Each part is a pure function of its
inputs: which finishes first changes no bit of the result.
"""
from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager


@contextmanager
def beside(work, *args):
    """A Future of ``work(*args)`` run on its own thread while the block runs (None where work is
    None: nothing to run). The block takes its value with ``.result()``, which raises what the
    work raised; leaving the block waits for the work, so no thread outlives it."""
    if work is None:
        yield None
        return
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="aov-beside")
    try:
        future: Future = pool.submit(work, *args)
        yield future
    finally:
        pool.shutdown(wait=True)
