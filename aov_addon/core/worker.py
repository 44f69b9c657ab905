"""Run a bake's GPU work on its own thread, with its own GL context, and report progress.

bpy cannot be imported here, nor touched by the work: it runs on another thread than Blender's.
``make_steps(ctx)`` returns a generator of (fraction, text) that ends by returning the result (the
shape of ``CameraPassRenderer.steps``). A thread of its own keeps the bake's standalone context
apart from the one Blender draws with (a thread has one current GL context, and a desktop driver
may refuse an EGL context on a thread that holds a GLX one), and keeps Blender's UI responsive.

The caller polls (a modal operator's timer) or waits (background mode); ``cancel`` closes the
generator on the worker thread, which releases what it made, and the context is released at the
end in every case.
"""
from __future__ import annotations

import threading
import time

from .errors import BakeCancelled
from .gl_context import create_context, renderer_string
from .progress import eta_text
from .steps import drive

__all__ = ["BakeCancelled", "BakeWorker"]


class BakeWorker:
    def __init__(self, make_steps, backend: str | None = None, name: str = "aov-bake"):
        self._make_steps = make_steps
        self._backend = backend
        self._cancel = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.fraction = 0.0
        self.text = "starting"
        self.result = None
        self.error: BaseException | None = None
        self.cancelled = False
        self.gl_renderer = ""
        self.started_at = 0.0
        self.seconds = 0.0

    # -- the worker thread -------------------------------------------------------------------
    def _run(self):
        ctx = None
        try:
            ctx = create_context(self._backend)
            self.gl_renderer = renderer_string(ctx)
            try:
                self.result = drive(self._make_steps(ctx), self._set_progress, self._cancel.is_set)
            except BakeCancelled:
                self.cancelled = True
        except BaseException as error:  # handed to the caller's thread, never swallowed
            self.error = error
        finally:
            if ctx is not None:
                ctx.release()
            self.seconds = time.perf_counter() - self.started_at

    def _set_progress(self, fraction, text):
        with self._lock:
            self.fraction, self.text = float(fraction), str(text)

    # -- the caller's thread -----------------------------------------------------------------
    def start(self) -> "BakeWorker":
        self.started_at = time.perf_counter()
        self._thread.start()
        return self

    @property
    def done(self) -> bool:
        return not self._thread.is_alive()

    def progress(self) -> tuple[float, str]:
        with self._lock:
            return self.fraction, self.text

    def status_text(self) -> str:
        """'AOV: occlusion volumes 40/80 · 47% · about 3 s left' for the status bar."""
        fraction, text = self.progress()
        return f"{text} · {fraction * 100:.0f}% · {eta_text(fraction, time.perf_counter() - self.started_at)}"

    def cancel(self, timeout: float | None = None) -> None:
        """Ask the work to stop after its current step and wait for it."""
        self._cancel.set()
        self._thread.join(timeout)

    def join(self, timeout: float | None = None) -> None:
        """Wait for the work to end (its outcome is then in ``outcome()``)."""
        self._thread.join(timeout)

    def wait(self, progress=None, interval: float = 0.05):
        """Block until done; returns the result, raises the work's error or ``BakeCancelled``.
        ``progress(fraction, text)`` is called while waiting."""
        while not self.done:
            self._thread.join(interval)
            if progress is not None:
                progress(*self.progress())
        return self.outcome()

    def outcome(self):
        """The result of a finished worker (raises its error, or ``BakeCancelled``)."""
        if not self.done:
            raise RuntimeError("the bake is still running")
        if self.error is not None:
            raise self.error
        if self.cancelled:
            raise BakeCancelled("the bake was cancelled")
        return self.result
