"""Several distances δ in one image (``--delta 0.25,0.5,1,2``, up to four): one pass per δ, their
accessibilities packed into the image's channels (``image_io.packed_rgba``: R, G, B, then A when
four; A stays the coverage for fewer). bpy is not imported here."""
from __future__ import annotations

from .steps import rescaled


def each_delta(ctx, every: list, one_pass):
    """Steps of ``one_pass(ctx, i)`` for each δ of ``every`` (BakeSettings) in turn, the fractions
    shared out; returns their results in that order."""
    results = []
    for i, settings in enumerate(every):
        results.append((yield from rescaled(one_pass(ctx, i), i / len(every), (i + 1) / len(every),
                                            f"δ = {settings.delta:g} ({i + 1}/{len(every)})")))
    return results


def delta_attributes(every: list) -> dict:
    """The EXR metadata of packed distances (none for one): ``aov:deltas`` = 'δ1,δ2,…'."""
    return {"deltas": ",".join(f"{s.delta:g}" for s in every)} if len(every) > 1 else {}


def packed_report(every: list, covered: list) -> dict:
    """The JSON of several distances: ``deltas``, ``channels`` and, per δ in channel order, the
    mean accessibility of ``covered`` (each δ's covered values)."""
    return {"deltas": [s.delta for s in every], "channels": "RGBA"[:len(every)],
            "mean_accessibility_per_delta": [float(c.mean()) if c.size else 1.0 for c in covered]}
