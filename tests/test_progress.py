"""The command line's progress (core/progress.py): a redrawn bar on a terminal, a line every
``interval`` seconds in a log, nothing for a short bake; and the CLI's stderr with and without
--quiet (stdout's last line stays the JSON)."""
import io
import json
import subprocess
import sys
from pathlib import Path

import needs
from aov_addon.core.progress import Progress, eta_text

ROOT = Path(__file__).resolve().parents[1]


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


class Terminal(io.StringIO):
    def isatty(self):
        return True


def feed(progress, clock, times):
    for t in times:
        clock.now = t
        progress(t / times[-1], f"step at {t}")


def test_a_log_gets_a_line_every_interval_and_nothing_in_the_first_second():
    clock, log = Clock(), io.StringIO()
    progress = Progress("scene.blend", stream=log, interval=5.0, clock=clock)
    feed(progress, clock, [0.2, 0.5, 0.9, 1.5, 3.0, 6.4, 6.6, 12.0, 20.0])
    lines = log.getvalue().splitlines()
    # 1.5 s (the first after the quiet second), then ≥ 5 s apart: not 6.4 (4.9 s after), 6.6, 12.0, 20.0
    assert [line.split(" | ")[-1] for line in lines] == ["2 s elapsed", "7 s elapsed", "12 s elapsed", "20 s elapsed"]
    assert lines[0] == f"aov: scene.blend: 8% step at 1.5 | {eta_text(1.5 / 20, 1.5)} | 2 s elapsed"
    assert lines[2] == f"aov: scene.blend: 60% step at 12.0 | {eta_text(0.6, 12.0)} | 12 s elapsed"
    progress.close()
    assert not log.getvalue().endswith("\n\n")


def test_a_terminal_gets_one_line_redrawn_and_ended():
    clock, tty = Clock(), Terminal()
    progress = Progress("", stream=tty, clock=clock)
    feed(progress, clock, [0.5, 2.0, 2.05, 4.0])
    progress.close()
    text = tty.getvalue()
    assert text.count("\r\033[K") == 2 and text.endswith("\n") and text.count("\n") == 1
    last = text.split("\r\033[K")[-1]
    assert last.startswith("aov: [########################] 100% step at 4.0 · ")


def test_a_short_bake_prints_nothing():
    clock, log = Clock(), io.StringIO()
    progress = Progress("x", stream=log, clock=clock)
    feed(progress, clock, [0.1, 0.4, 0.99])
    progress.close()
    assert log.getvalue() == ""


def bake(tmp_path, *extra):
    args = [sys.executable, "-m", "aov_addon", "bake", str(ROOT / "sample_blends" / "boxes.blend"),
            "--delta", "1.0", "--width", "2048", "--height", "1152", "--out", str(tmp_path / "a.exr"), *extra]
    return subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=300)


@needs.bpy
def test_the_command_line_reports_progress_unless_quiet(tmp_path):
    """A bake of a few seconds: progress lines on stderr in a log; none with --quiet; the JSON
    last on stdout both ways, with the same image."""
    loud, quiet = bake(tmp_path), bake(tmp_path, "--quiet")
    assert loud.returncode == 0 and quiet.returncode == 0, loud.stderr + quiet.stderr
    lines = loud.stderr.strip().splitlines()
    assert lines and all(line.startswith("aov: boxes.blend: ") and " elapsed" in line for line in lines), lines
    assert quiet.stderr == ""
    first, second = (json.loads(p.stdout.strip().splitlines()[-1]) for p in (loud, quiet))
    assert first["mean_accessibility"] == second["mean_accessibility"] and first["pixels"] == 2048 * 1152
