"""What farm engines need of the bake command (farm/openjd, farm/flamenco): a task's report file,
and the job's last step that collects them.

* ``write_report(path, …)``: ``bake --report PATH`` writes one JSON file per task, on success and
  on failure (an engine may keep no stdout of a failed task): ``ok``, the scene files and frames it
  was given, each finished bake's own report under ``bakes``, and ``failed`` (scene, frame, error)
  where one failed. Written through a temporary file and a rename: it is whole or absent.
* ``collect(outdir, scenes, frames)``: ``aov collect OUTDIR --scenes … --frames …`` reads every
  report in OUTDIR/reports, checks that each (scene, frame) finished and that its outputs exist,
  and writes OUTDIR/manifest.json; a missing frame is an error that names it.

bpy is not imported here.
"""
from __future__ import annotations

import json
from pathlib import Path

from .batch import parse_frames
from .core import files
from .core.errors import BakeError

REPORTS = "reports"
MANIFEST = "manifest.json"


def _write_json(path: Path, data: dict) -> None:
    with files.replacing(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=1, allow_nan=False)
            f.write("\n")


def write_report(path, scenes, frames: str | None, bakes: list, failed: dict | None) -> None:
    """One task's report (see the module's docstring)."""
    _write_json(Path(path), {"ok": failed is None, "scenes": [str(s) for s in scenes], "frames": frames,
                             "bakes": bakes, "failed": failed})


def _outputs(bake: dict) -> list[str]:
    return [bake[k] for k in ("out", "preview", "save") if k in bake]


def collect(outdir, scenes, frames: str | None) -> dict:
    """OUTDIR/manifest.json from OUTDIR/reports/*.json; raises BakeError naming every (scene, frame)
    that has no finished bake or whose output is missing."""
    outdir = Path(outdir)
    wanted = [(str(Path(s).resolve()), f) for s in scenes for f in (parse_frames(frames) or [None])]
    found: dict = {}
    for report_path in sorted((outdir / REPORTS).glob("*.json")):
        report = json.loads(report_path.read_text(encoding="utf-8"))
        for bake in report["bakes"]:
            key = (str(Path(bake["scene"]).resolve()), bake.get("frame"))
            found[key] = {**bake, "report": str(report_path)}
    missing = [(s, f) for s, f in wanted if s not in {k[0] for k in found} or (s, f) not in found]
    absent = [(key, out) for key in wanted if key in found for out in _outputs(found[key])
              if not Path(out).is_file()]
    if missing or absent:
        said = [f"{Path(s).name} frame {f}" for s, f in missing] + \
               [f"{Path(s).name} frame {f} ({out} is gone)" for (s, f), out in absent]
        raise BakeError(f"{len(said)} bake(s) did not finish: {', '.join(said[:20])}"
                        f"{' …' if len(said) > 20 else ''}; rerun their tasks")
    manifest = {"outdir": str(outdir), "frames": frames,
                "bakes": [{"scene": s, "frame": f, "outputs": _outputs(found[(s, f)]),
                           "report": found[(s, f)]["report"], "seconds": found[(s, f)]["seconds"]}
                          for s, f in wanted]}
    _write_json(outdir / MANIFEST, manifest)
    return {"manifest": str(outdir / MANIFEST), "bakes": len(wanted)}
