"""The command line's progress on stderr (stdout's last line stays the JSON report).

On a terminal, one line redrawn in place: a bar, the percentage, the step and the time left. In a
log (stderr not a terminal: a farm, ``openjd run``, a pipe) a plain line every ``interval`` seconds,
as Cycles prints ``Fra: … | Remaining``. Nothing for a bake that ends within ``quiet_for`` seconds,
and nothing at all with ``--quiet``.
"""
from __future__ import annotations

import sys
import time

BAR = 24


class Progress:
    def __init__(self, label: str = "", stream=None, interval: float = 5.0, quiet_for: float = 1.0,
                 clock=time.monotonic):
        self.stream = sys.stderr if stream is None else stream
        self.label = label
        self.interval = interval
        self.quiet_for = quiet_for
        self.clock = clock
        self.terminal = bool(getattr(self.stream, "isatty", lambda: False)())
        self.started = clock()
        self.last = None            # when the last line was printed
        self.drawn = False          # a terminal line waits for its newline

    def __call__(self, fraction: float, text: str) -> None:
        now = self.clock()
        elapsed = now - self.started
        if elapsed < self.quiet_for:
            return
        wait = 0.1 if self.terminal else self.interval
        if self.last is not None and now - self.last < wait:
            return
        self.last = now
        fraction = min(max(float(fraction), 0.0), 1.0)
        left = eta_text(fraction, elapsed)
        head = f"aov: {self.label}: " if self.label else "aov: "
        if self.terminal:
            filled = int(round(fraction * BAR))
            line = f"{head}[{'#' * filled}{'.' * (BAR - filled)}] {fraction:4.0%} {text} · {left}"
            self.stream.write("\r\033[K" + line)
            self.drawn = True
        else:
            self.stream.write(f"{head}{fraction:.0%} {text} | {left} | {elapsed:.0f} s elapsed\n")
        self.stream.flush()

    def close(self) -> None:
        """End a terminal's line (before the next output or an error)."""
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()
            self.drawn = False


def eta_text(fraction: float, elapsed: float) -> str:
    """Estimated time left from the fraction done after ``elapsed`` seconds."""
    if fraction <= 0.02 or elapsed < 0.5:
        return "estimating time left"
    left = elapsed * (1.0 - fraction) / fraction
    if left < 60:
        return f"about {left:.0f} s left"
    return f"about {left / 60:.0f} min left"
