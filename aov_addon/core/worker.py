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

__all__ = ["BakeCancelled", "BakeWorker", "SteppedBake"]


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

    def advance(self, _budget: float = 0.0) -> None:
        """Nothing: the worker's thread advances the work (``SteppedBake`` shares this interface)."""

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


class SteppedBake:
    """``BakeWorker``'s interface for work that must run on the caller's thread (Blender's gpu
    module belongs to its main thread): ``advance(budget)`` runs steps for about ``budget``
    seconds (a modal operator's timer calls it), ``join`` runs them to the end. ``make_context()``
    gives the GL context, released at the end in every case."""

    def __init__(self, make_steps, make_context, renderer_string=renderer_string):
        self._make_steps, self._make_context = make_steps, make_context
        self._renderer_string = renderer_string
        self._ctx = self._steps = None
        self.fraction, self.text = 0.0, "starting"
        self.result = None
        self.error: BaseException | None = None
        self.cancelled = False
        self.done = False
        self.gl_renderer = ""
        self.started_at = 0.0
        self.seconds = 0.0

    def start(self) -> "SteppedBake":
        self.started_at = time.perf_counter()
        try:
            self._ctx = self._make_context()
            self.gl_renderer = self._renderer_string(self._ctx)
            self._steps = self._make_steps(self._ctx)
        except BaseException as error:
            self._end(error=error)
        return self

    def advance(self, budget: float = 0.05) -> None:
        """Run steps until ``budget`` seconds have passed or the work ends."""
        until = time.perf_counter() + budget
        while not self.done:
            try:
                self.fraction, self.text = next(self._steps)
            except StopIteration as stop:
                self.result = stop.value
                self._end()
            except BaseException as error:
                self._end(error=error)
            if time.perf_counter() >= until:
                return

    def _end(self, error: BaseException | None = None, cancelled: bool = False) -> None:
        self.error, self.cancelled = error, cancelled
        try:
            close = getattr(self._steps, "close", None)
            if close is not None:
                close()  # a generator closed early releases what it made
        finally:
            self._steps = None
            if self._ctx is not None:
                self._ctx.release()
                self._ctx = None
            self.done = True
            self.seconds = time.perf_counter() - self.started_at

    def progress(self) -> tuple[float, str]:
        return self.fraction, self.text

    def status_text(self) -> str:
        return BakeWorker.status_text(self)

    def cancel(self, timeout: float | None = None) -> None:
        if not self.done:
            self._end(cancelled=True)

    def join(self, timeout: float | None = None) -> None:
        while not self.done:
            self.advance(1.0)

    def wait(self, progress=None, interval: float = 0.05):
        while not self.done:
            self.advance(interval)
            if progress is not None:
                progress(*self.progress())
        return self.outcome()

    outcome = BakeWorker.outcome
