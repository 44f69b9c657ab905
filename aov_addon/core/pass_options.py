"""How a camera pass runs, apart from what it computes (``BakeSettings``): its draw-call size and
the switches of its optimisations.

bpy cannot be imported here. Every switch gives the same image (to float32 rounding); the
benchmark turns them off one at a time for its before/after rows (bench/run_bench.py), and tests
hold each path to the default one.
"""
from __future__ import annotations

from dataclasses import dataclass

# prisms per draw call at CHUNK_PIXELS pixels or more: bounds GPU memory and the time between
# progress steps
PRISM_CHUNK = 8192
# a draw's time goes with the pixels its prisms cover, so with the image's pixels: below this many
# a draw takes proportionally more prisms (``prisms_per_draw``, at most MAX_CHUNK). Software GL
# spends ~3 ms on each draw apart from its prisms: the bunny subdivided to 1.7M triangles at
# 160×90 took 237 draws and 5.7 s of volumes, 15 draws 4.2 s (bench/REPORT.md, Performance work)
CHUNK_PIXELS = 1280 * 720
MAX_CHUNK = 1 << 17
# draw only the prisms within reach of the visible receivers' bounds (``prisms_reaching_receivers``):
# off by default, as on the benchmark's scenes it culls under 1 % of the prisms beyond the
# δ-expanded frustum and its readback and min/max cost more than that saves (bench/REPORT.md)
RECEIVER_CULLING = False
# pick each prism's entry or exit faces from the G-buffer (``PassOptions.face_choice``) only where
# the pixels are at least this many times the prisms: the choice costs ~3 µs of CPU a prism, and it
# saves shading in proportion to the pixels a prism covers (Sibenik at 1280×720, 30 pixels a prism:
# volumes −13 %; at 320×180, 2 a prism, the choice cost more than it saved)
FACE_CHOICE_PIXELS = 8


@dataclass(frozen=True)
class PassOptions:
    """Options of ``CameraPassRenderer.steps``; the defaults are the fastest exact pass."""

    chunk: int | None = None
    """prisms per draw call (and between two progress steps); None: ``prisms_per_draw`` of the
    pass's pixels"""
    entry_faces: bool = True
    """False: every prism drawn by its exit faces (the slower reference path)"""
    frustum_culling: bool = True
    """False: every triangle and prism drawn, however far outside the view"""
    reuse: bool = True
    """False: the view is prepared even where an identical one is kept (``prepared_view.prepare``)"""
    quad_pairs: bool = True
    """False: every triangle is its own prism (no coplanar pairs as quads, ``quads``)"""
    keep_buffers: bool = True
    """False: the vertex buffers are uploaded for this pass only (else kept with the view's on the
    GPU, ``CameraPassRenderer.kept_bytes``; a cancel keeps only complete ones)"""
    back_face_culling: bool = True
    """False: one-sided triangles' boxes reach behind their plane too"""
    receiver_culling: bool = RECEIVER_CULLING
    """True: only the prisms within reach of the visible receivers' bounds are drawn"""
    mask_direct: bool = False
    """True: the union rule tests every ray for its masks (no edge table; the same bits, slower)"""
    bent: bool = False
    """True: the union rule's ray masks come back too, as ``CameraResult.unblocked`` (bent normals)"""
    face_choice: bool = True
    """False: every prism drawn by its entry faces but those around the eye (exit faces where
    ``prisms_seen_through`` finds the receivers mostly behind a prism: the same image to float32
    rounding, the order of the additions aside)"""
    union_path: str | None = None
    """how the union rule runs: 'atomics' (masks ORed by image atomics, GL 4.2) or 'gather' (the
    G-buffer's receivers through the gather); None: atomics where the context has them"""
    count_fragments: bool = False
    """True: the prisms' fragments that add anything (the shader's discards and the depth test
    aside) are counted by an occlusion query, ``stats["fragments_contributing"]`` (the benchmark's)"""


def prisms_per_draw(pixels: int, chunk: int | None = None) -> int:
    """The prisms a draw call of a pass of ``pixels`` takes: ``chunk`` where given, else PRISM_CHUNK
    scaled up by how many times fewer pixels than CHUNK_PIXELS it has, at most MAX_CHUNK."""
    if chunk is not None:
        return int(chunk)
    return int(min(MAX_CHUNK, PRISM_CHUNK * max(1, CHUNK_PIXELS // max(int(pixels), 1))))
