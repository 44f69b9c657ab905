"""What every GL program that includes shaders/aov_kernel.glsl needs: its defines, its uniforms
and the union rule's edge table.

bpy cannot be imported here, nor moderngl (Blender's gpu path builds its shaders from these
defines too). The camera pass, the gather and the viewport preview all compile the one kernel
with these values, so that their results agree.
"""
from __future__ import annotations

import numpy as np

from . import precision, raymask
from .kernel import LOG_SPAN, gauss_legendre_01, split_nodes
from .settings import BakeSettings
from .tolerance import TOL


# A camera receiver inside a twin (a coincident face facing against its own: a wall modelled with
# both sides) keeps this share of its accessibility. Cycles' AO rays from such a point start on
# either side of the twin by rounding, anew for each sample's hit point, and those behind it hit it
# at t ≈ 0: on Sibenik's 185 such pixels Cycles gives 0.496 of the open value (median, both
# falloffs, seeds agreeing to ±0.05). A bake's receivers are fixed points, and Cycles' bake is
# black at 95 % of them: the gather blocks them fully (gather.frag without AOV_GATHER_EYE).
TWIN_OPEN = 0.5
# So does one inside its own face and a copy of it (a coincident face along its own). Coincident
# means within this fraction of the edge-on threshold of the receiver: 2 ulps of its distance to
# the eye (the threshold is 64, a bound on the G-buffer's rounding, whose real error is about one):
# only faces that coincide to rounding are a coin flip for Cycles. Farther off (a leaf's two sides
# a hair apart) its camera ray meets the nearer face and the AO rays from it never meet the other.
# Measured (camera pass, every pixel, linear): Sibenik's copies lie within 0.026 of the threshold
# and 1/32 keeps them (0.0295 -> 0.0074; 1/64 keeps fewer: 0.0111); the Sponza ivy's leaves have
# their two sides 0.04-0.8 of it apart, where Cycles is open (1 of it: 0.0083 -> 0.0153, 1/32: 0.0086).
COINCIDENT = 1.0 / 32.0


def resolve_defines(settings: BakeSettings, mixed: bool = False) -> dict:
    """{name: value} of resolve.frag's #defines (camera pass and viewport preview); mixed:
    occluders of both falloffs (an object's own falloff)."""
    if settings.compensation == "union":
        return {**kernel_defines(settings), "AOV_UNION": True, "AOV_FALLOFF_MIXED": mixed}
    return {"AOV_SIDES_MAX": settings.compensation == "objects", "AOV_TWIN_OPEN": float(TWIN_OPEN)}


def kernel_defines(settings: BakeSettings) -> dict:
    """{name: value} of the kernel's #defines for these settings (falloff, rule, nodes, tolerances)."""
    union = {"AOV_EDGE_RES": raymask.EDGE_RES} if settings.compensation == "union" else {}
    return {**union,
        "AOV_FALLOFF_LINEAR" if settings.falloff == "linear" else "AOV_FALLOFF_STEP": True,
        {"exact": "AOV_RULE_EXACT", "quadrature": "AOV_RULE_QUADRATURE"}.get(
            settings.rule, "AOV_RULE_PAPER"): True,  # split: paper
        "AOV_NODES_LOG": split_nodes(settings.nodes)[0],
        "AOV_NODES_LIN": split_nodes(settings.nodes)[1],
        "AOV_LOG_SPAN": float(LOG_SPAN),
        "AOV_COPLANAR": float(TOL.coplanar),
        "AOV_EDGE_ON_PER_SIZE": float(TOL.edge_on_per_size),
        "AOV_CUT_SIZE": float(precision.SIZE),
        "AOV_COPLANAR_PER_DISTANCE": float(TOL.coplanar_per_distance),
        "AOV_CROSS_FLOOR": float(TOL.cross_floor),
        "AOV_PRISM_MARGIN_SIZE": float(TOL.prism_margin_size),
        "AOV_PRISM_MARGIN": float(TOL.prism_margin),
        "AOV_DEGENERATE_AREA": float(TOL.degenerate_area_rel),
        "AOV_TWIN_OPEN": float(TWIN_OPEN),
        "AOV_COINCIDENT": float(COINCIDENT),
    }


def node_arrays(settings: BakeSettings, parts=("log", "lin")) -> dict:
    """{uniform name: (count,) float32}: the Gauss–Legendre nodes and weights on [0, 1] of the
    exact linear falloff's ``parts`` (``aov_log_x``, ``aov_log_w``, ``aov_lin_x``, ``aov_lin_w``)."""
    arrays = {}
    for part, count in zip(("log", "lin"), split_nodes(settings.nodes)):
        if part in parts:
            xs, ws = gauss_legendre_01(count)
            arrays[f"aov_{part}_x"] = np.asarray(xs, np.float32)
            arrays[f"aov_{part}_w"] = np.asarray(ws, np.float32)
    return arrays


def set_kernel_uniforms(prog, settings: BakeSettings) -> None:
    """The kernel's uniforms (``node_arrays``) on any moderngl program that includes
    aov_kernel.glsl; programs without them (step, paper) are left alone."""
    parts = [part for part in ("log", "lin") if prog.get(f"aov_{part}_x", None) is not None]
    for name, values in node_arrays(settings, parts).items():
        prog[name].write(values.tobytes())


def edge_table_texture(ctx):
    """``raymask.edge_table`` as the RGBA32UI texture the union rule's shaders read."""
    table = raymask.edge_table()
    tex = ctx.texture((table.shape[1], table.shape[0]), 4, table.tobytes(), dtype="u4")
    tex.filter = (ctx.NEAREST, ctx.NEAREST)
    return tex


# texture units of the alpha tables (shaders/aov_alpha.glsl), after every pass's own
ALPHA_UNITS = {"aov_alpha_records": 10, "aov_alpha_texels": 11, "aov_alpha_images": 12}
ALPHA_WIDTH = 2048   # the alpha tables' width (texels)


def alpha_defines() -> dict:
    from .alpha import SEE_THROUGH
    return {"AOV_ALPHA": True, "AOV_ALPHA_WIDTH": ALPHA_WIDTH, "AOV_SEE_THROUGH": float(SEE_THROUGH)}


def _wide_texture(ctx, values: np.ndarray, components: int):
    """An ALPHA_WIDTH-wide float texture of ``values`` (entries × components), zero padded."""
    values = np.asarray(values, np.float32).reshape(-1, components)
    rows = max(1, -(-len(values) // ALPHA_WIDTH))
    data = np.zeros((rows * ALPHA_WIDTH, components), np.float32)
    data[:len(values)] = values
    tex = ctx.texture((ALPHA_WIDTH, rows), components, data.tobytes(), dtype="f4")
    tex.filter = (ctx.NEAREST, ctx.NEAREST)
    return tex


def alpha_textures(ctx, rec: np.ndarray, images: tuple) -> list:
    """The alpha tables of shaders/aov_alpha.glsl, bound to ALPHA_UNITS: records (m, 3, 4) float32
    (``alpha.records``) and the images' (texels, table) (``alpha.image_table``)."""
    texels, table = images
    made = [_wide_texture(ctx, rec.reshape(-1, 4), 4), _wide_texture(ctx, texels, 1)]
    tab = ctx.texture((len(table), 1), 4, np.ascontiguousarray(table, np.float32).tobytes(), dtype="f4")
    tab.filter = (ctx.NEAREST, ctx.NEAREST)
    made.append(tab)
    for tex, unit in zip(made, ALPHA_UNITS.values()):
        tex.use(unit)
    return made


def set_alpha_units(prog) -> None:
    for name, unit in ALPHA_UNITS.items():
        prog[name].value = unit
