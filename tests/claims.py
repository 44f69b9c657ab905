"""Every number the README or docs/ state that a test asserts: their words, the limit the test
asserts, the last measurement and the test.

Tests read their limits from here (``claims.limit(key)``, or ``claims.group(prefix)`` for a table);
tests/test_claims.py checks that the README or docs/ (README.md and docs/*.md but docs/CLAIMS.md)
still say each phrase, that each named test exists in a file that names the claim, that each
measurement is within its limit with the headroom stated (at most 3× unless ``note`` says why), and
that docs/CLAIMS.md is this table:

    .venv/bin/python tests/claims.py > docs/CLAIMS.md
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Claim:
    readme: str              # the words of the README or docs/, verbatim (whitespace aside)
    limit: float             # what the test asserts: value ≤ limit (≥ where at_least)
    measured: float | None   # the last measurement (None: the docs state the bound itself)
    test: str                # tests/FILE.py::FUNCTION
    note: str = ""           # why the headroom, where it is over 3×
    at_least: bool = False
    source: str = ""         # the engine's tolerance the test asserts instead ("TOL.gl_vs_numpy")


def _table_rows(prefix, test, rows, bias_limit, bias_note):
    """Claims of an accuracy table (docs/accuracy.md): per row key, (row prefix, RMSE limit, RMSE,
    |bias|)."""
    out = {}
    for key, (row, rmse_limit, rmse, bias) in rows.items():
        out[f"{prefix}.{key}.rmse"] = Claim(row, rmse_limit, rmse, test)
        out[f"{prefix}.{key}.bias"] = Claim(row, bias_limit, bias, test, bias_note)
    return out


KERNEL_ULPS = ("float64 sums of a few terms scaled by π: another libm or BLAS moves them by a few "
               "ulps, so the limit is 1e-14 whatever the measurement")
SAMPLER = ("Cycles' sampler is quasi-Monte-Carlo and seeded: 2.7e-4 is also the σ of the Monte Carlo "
           "prediction of the tilted case; every rule it tells apart is 0.06 or more away")
ZERO_BIAS = ("a bias the README rounds to ±0.0000–0.0005: the limit is well under each RMSE limit, "
             "so that the bias check can fail on its own")

CLAIMS: dict[str, Claim] = {
    # -- the kernel against mpmath (docs/design.md: What it computes; docs/accuracy.md)
    "kernel.linear": Claim("it matches the independent mpmath reference within 1.1e-13", 2e-13, 1.08e-13,
                           "tests/test_kernel.py::test_linear_is_exact"),
    "kernel.step": Claim("within 1.4e-15 for step and 4e-16 for the paper rule", 1e-14, 1.33e-15,
                         "tests/test_kernel.py::test_step_is_exact", KERNEL_ULPS),
    "kernel.paper": Claim("within 1.4e-15 for step and 4e-16 for the paper rule", 1e-14, 3.3e-16,
                          "tests/test_kernel.py::test_paper_rule", KERNEL_ULPS),
    "kernel.quadrature": Claim("within 2.4e-3 of the exact linear obscurance per triangle with 4", 3e-3, 2.4e-3,
                               "tests/test_kernel.py::test_linear_quadrature_converges"),
    # -- levels of detail (README › Levels of detail)
    "lod.radius_kernel": Claim("the kernel clipped to a radius matches mpmath within 5.3e-16", 1e-14, 5.3e-16,
                               "tests/test_lod.py::test_radius_against_mpmath", KERNEL_ULPS),
    "lod.sphere_offset": Claim("every corner of a level lies within 0.011 of its cell of a tessellated sphere",
                               0.03, 0.011, "tests/test_lod.py::test_levels_stay_on_a_smooth_surface"),
    "lod.sphere_rmse.linear": Claim("differs from it by an RMSE of 0.0024 (linear) and 0.0032 (step)", 0.004, 0.0024,
                                    "tests/test_lod.py::test_lod_against_exact_on_a_tessellated_sphere"),
    "lod.sphere_rmse.step": Claim("differs from it by an RMSE of 0.0024 (linear) and 0.0032 (step)", 0.005, 0.0032,
                                  "tests/test_lod.py::test_lod_against_exact_on_a_tessellated_sphere"),
    "lod.bunny_rmse": Claim("the bunny's step pass with levels is within an RMSE of 0.0022 of the one without",
                            0.003, 0.0022, "tests/test_lod.py::test_lod_on_the_bunny_against_exact"),
    "lod.plane_rim.step": Claim("a fine patch of a plane in a ring of large triangles occludes with levels as one "
                                "quad does within an RMSE of 0.0021 (step) and 0.0017 (linear)", 0.003, 0.0021,
                                "tests/test_lod.py::test_levels_meet_the_exact_triangles_they_border"),
    "lod.plane_rim.linear": Claim("a fine patch of a plane in a ring of large triangles occludes with levels as one "
                                  "quad does within an RMSE of 0.0021 (step) and 0.0017 (linear)", 0.003, 0.0017,
                                  "tests/test_lod.py::test_levels_meet_the_exact_triangles_they_border"),
    "glsl.arctangent": Claim("its own arctangent is within 2.8e-7 rad of numpy's", 3.5e-7, 2.76e-7,
                             "tests/test_union.py::test_glsl_arctangent_against_numpy"),
    "glsl.mpmath.step": Claim("within 1.1e-5 (step) and 5.1e-5 (linear) of the reference", 3e-5, 1.1e-5,
                              "tests/test_union.py::test_glsl_kernel_on_the_mpmath_cases"),
    "glsl.mpmath.linear": Claim("within 1.1e-5 (step) and 5.1e-5 (linear) of the reference", 1e-4, 5.1e-5,
                                "tests/test_union.py::test_glsl_kernel_on_the_mpmath_cases"),
    # -- the bake on Blender's gpu module against the moderngl path (README › Blender's GPU module)
    "gpu_path_camera": Claim("the camera bake equals the moderngl path bit for bit where both OR the masks with "
                             "image atomics (asserted within 1e-5)", 1e-5, 0.0,
                             "tests/test_gpu_path.py::test_every_target_equals_the_moderngl_path",
                             "measured 0 (array_equal is asserted too); 1e-5 is the issue's bound between paths"),
    "gpu_path_camera_gather": Claim("through the gather it is within 1e-4 of the moderngl path (3.6e-5 on the room)",
                                    1e-4, 3.6e-5, "tests/test_gpu_path.py::test_every_target_equals_the_moderngl_path"),
    "gpu_path_vulkan": Claim("Blender's Vulkan backend gives what its OpenGL one does on the same route within 1e-5", 1e-5, 1.2e-7,
                             "tests/test_e2e.py::test_the_wheel_free_zip_bakes_on_blenders_gpu_module",
                             "two Vulkan and OpenGL drivers of one Mesa; 1e-5 is the float32 room the "
                             "issue allows between paths, the measurement is a few ulps"),
    # -- bent normals (README › Bent normals)
    "bent.half_space_degrees": Claim("within 0.05° of the exact direction beside an infinite wall (0.028°)", 0.05,
                                     0.028, "tests/test_bent_normals.py::test_open_hemisphere_gives_the_normal_and_a_wall_bends_it_away"),
    "bent.twin_p99_degrees": Claim("the GL masks' bent normals equal the float64 masks' (0.00° measured, 0.01° asserted)",
                                   0.01, 0.0, "tests/test_bent_normals.py::test_camera_pass_bent_normals_equal_the_float64_masks",
                                   "the masks are equal bit for bit; the limit is float32 rounding of the directions"),
    "bent.bvh_median_degrees": Claim("against Blender's BVH ray tracer (2,048 rays a pixel): median 1.3°, 90th "
                                     "percentile 2.2°", 3.0, 1.33,
                                     "tests/test_bent_normals_blender.py::test_bent_normals_match_blenders_ray_tracer"),
    "bent.bvh_p90_degrees": Claim("against Blender's BVH ray tracer (2,048 rays a pixel): median 1.3°, 90th "
                                  "percentile 2.2°", 5.0, 2.16,
                                  "tests/test_bent_normals_blender.py::test_bent_normals_match_blenders_ray_tracer"),
    "bent.paths_degrees": Claim("the two GL paths' bent normals agree within 0.08° (0.028° on the room)", 0.08, 0.028,
                                "tests/test_e2e.py::test_gui_modal_bakes_cancel_and_screenshot"),
    "bent.tangent_frame": Claim("tangent space equals the world vectors in the UV map's frame within 1e-6", 1e-6,
                                0.0, "tests/test_bent_normals_blender.py::test_tangent_space_bent_normals_follow_the_uv_frame",
                                "a plane's MikkTSpace tangents are exact (0 measured); the limit is float32 rounding"),
    # -- fuzzing: |GL − twin| over 10⁶ cases a falloff (docs/design.md: What it computes)
    "fuzz.random.step": Claim("2.7e-6 / 4.3e-5 random", 7e-6, 2.65e-6, "tests/test_fuzz.py::test_glsl_kernel_against_its_twin"),
    "fuzz.random.linear": Claim("2.7e-6 / 4.3e-5 random", 1e-4, 4.30e-5, "tests/test_fuzz.py::test_glsl_kernel_against_its_twin"),
    "fuzz.tiny.step": Claim("7.3e-7 tiny", 2e-6, 7.19e-7, "tests/test_fuzz.py::test_glsl_kernel_against_its_twin"),
    "fuzz.tiny.linear": Claim("7.3e-7 tiny", 2e-6, 7.31e-7, "tests/test_fuzz.py::test_glsl_kernel_against_its_twin"),
    "fuzz.straddling.step": Claim("1.6e-6 / 1.0e-4 across the tangent plane", 4e-6, 1.64e-6,
                                  "tests/test_fuzz.py::test_glsl_kernel_against_its_twin"),
    "fuzz.straddling.linear": Claim("1.6e-6 / 1.0e-4 across the tangent plane", 2.5e-4, 1.01e-4,
                                    "tests/test_fuzz.py::test_glsl_kernel_against_its_twin"),
    "fuzz.far_receiver.step": Claim("2.6e-6 far from the camera", 7e-6, 2.64e-6, "tests/test_fuzz.py::test_glsl_kernel_against_its_twin"),
    "fuzz.far_receiver.linear": Claim("2.6e-6 far from the camera", 6e-6, 2.22e-6, "tests/test_fuzz.py::test_glsl_kernel_against_its_twin"),
    "fuzz.sliver.step": Claim("1.0e-3 / 8.3e-4 slivers", 2.5e-3, 1.03e-3, "tests/test_fuzz.py::test_glsl_kernel_against_its_twin"),
    "fuzz.sliver.linear": Claim("1.0e-3 / 8.3e-4 slivers", 2.4e-3, 8.28e-4, "tests/test_fuzz.py::test_glsl_kernel_against_its_twin"),
    "fuzz.edge_on.step": Claim("1.3e-4 a hair off the plane", 3.5e-4, 1.30e-4, "tests/test_fuzz.py::test_glsl_kernel_against_its_twin"),
    "fuzz.edge_on.linear": Claim("1.3e-4 a hair off the plane", 3.5e-4, 1.35e-4, "tests/test_fuzz.py::test_glsl_kernel_against_its_twin"),
    "fuzz.touching.step": Claim("8.8e-4 touching a corner", 2e-3, 8.82e-4, "tests/test_fuzz.py::test_glsl_kernel_against_its_twin"),
    "fuzz.touching.linear": Claim("8.8e-4 touching a corner", 2e-3, 8.82e-4, "tests/test_fuzz.py::test_glsl_kernel_against_its_twin"),
    # over 10⁷ cases (pytest -m slow) the tail across the tangent plane is longer than over 10⁶
    "fuzz10.straddling.step": Claim("5.8e-6 across the tangent plane (step) over 10⁷", 1.5e-5, 5.75e-6,
                                    "tests/test_fuzz.py::test_glsl_kernel_against_its_twin_on_ten_million_cases"),
    "fuzz.twin_mpmath": Claim("within 2.1e-8. The fuzzing", 5e-8, 2.1e-8, "tests/test_fuzz.py::test_twin_against_mpmath_on_random_cases"),
    # -- huge inputs (docs/design.md: Any δ; Huge triangles)
    "precision.any_delta": Claim("the camera pass and the gather equal the float64 kernel at that δ within 1e-4", 1e-4, None,
                                 "tests/test_precision.py::test_any_delta_matches_the_float64_kernel"),
    "precision.huge_floor.1": Claim("within 6e-6 (δ = 1)", 1.5e-5, 5.9e-6,
                                    "tests/test_precision.py::test_cube_on_a_huge_floor_is_the_cube_on_a_small_one"),
    "precision.huge_floor.10.linear": Claim("8.8e-5 linear and 6.2e-4 step (δ = 10)", 2e-4, 8.8e-5,
                                            "tests/test_precision.py::test_cube_on_a_huge_floor_is_the_cube_on_a_small_one"),
    "precision.huge_floor.10.step": Claim("8.8e-5 linear and 6.2e-4 step (δ = 10)", 1.2e-3, 6.2e-4,
                                          "tests/test_precision.py::test_cube_on_a_huge_floor_is_the_cube_on_a_small_one"),
    # -- the passes against each other
    "gl.numpy": Claim("GL pass equals the float64 numpy kernel pixel by pixel within 1e-4", 1e-4, None,
                      "tests/test_gl_pass.py::test_gl_matches_numpy_kernel", source="TOL.gl_vs_numpy"),
    "gather.numpy": Claim("The GL gather equals its float64 emulation (`gather_numpy`) within 1e-4", 1e-4, None,
                          "tests/test_gather.py::test_gl_gather_matches_numpy", source="TOL.gl_vs_numpy"),
    "gather.camera": Claim("the camera pass at the camera pass's own G-buffer receivers within 1e-4", 1e-4, None,
                           "tests/test_vertex_bake.py::test_gather_at_camera_receivers_equals_camera_pass",
                           source="TOL.gather_vs_camera"),
    "gather.million_mb": Claim("a 1M-vertex bake: 4 chunks of ≤ 24.1 MB", 24.5, 24.09,
                               "tests/test_gather.py::test_chunks_respect_memory_for_a_million_receivers"),
    "crease.step": Claim("within 1e-3 step and 5e-3 linear", 1e-3, 5.2e-4,
                         "tests/test_vertex_bake.py::test_crease_vertices_take_the_limit_from_inside_their_faces"),
    "crease.linear": Claim("within 1e-3 step and 5e-3 linear", 5e-3, 3.9e-3,
                           "tests/test_vertex_bake.py::test_crease_vertices_take_the_limit_from_inside_their_faces"),
    "union.copies.boxes": Claim("pixels on the boxes move by up to 0.016", 0.02, 0.0164,
                                "tests/test_union.py::test_coincident_copies_occlude_as_one"),
    "union.copies.floor": Claim("(up to 0.007 there)", 0.01, 0.0067,
                                "tests/test_union.py::test_coincident_copies_occlude_as_one"),
    "sparse.half": Claim("1/2² is within RMSE 0.020", 0.03, 0.020,
                         "tests/test_cli.py::test_sparse_sampling_is_close_to_every_pixel"),
    # -- the viewport preview
    "preview.camera_bake": Claim("the preview of the camera's matrices equals the camera bake within 1e-6", 1e-6, 6e-8,
                                 "tests/test_viewport.py::test_preview_of_the_camera_matrices_is_the_camera_bake",
                                 "one pass of the same matrices rebuilt from the view: float32 rounding only"),
    "upsample.numpy": Claim("equals the numpy filter within 1e-4 on average", 1e-4, None,
                            "tests/test_viewport.py::test_gpu_upsampling_equals_the_numpy_upsampling"),
    "gpu_path.max": Claim("within 1e-4 per pixel and 1e-6 on average", 1e-4, 3.2e-5,
                          "tests/test_gpu_preview.py::test_the_gpu_path_equals_the_camera_pass",
                          "the tolerance of every GL pass against another (TOL.gl_vs_numpy)"),
    "gpu_path.mean": Claim("within 1e-4 per pixel and 1e-6 on average", 1e-6, 1.3e-7,
                           "tests/test_gpu_preview.py::test_the_gpu_path_equals_the_camera_pass",
                           "a mean over pixels most of which differ by nothing: one pixel's rounding moves it"),
    "e2e_viewport.camera": Claim("within 2.3e-6 (camera view)", 1e-5, 2.3e-6,
                                 "tests/test_e2e_viewport.py::test_viewport_preview_matches_the_bake",
                                 "Blender's gpu module and moderngl on one llvmpipe: a mean of rounding differences"),
    "e2e_viewport.ortho": Claim("4e-8 (a user orthographic view, also with the quadrature rule)", 1e-6, 4e-8,
                                "tests/test_e2e_viewport.py::test_viewport_preview_matches_the_bake",
                                "a mean of a handful of pixels' rounding: one more pixel moves it by 1e-7"),
    "e2e_viewport.correlation": Claim("correlates 0.9972 (gpu) and 0.9972 (moderngl)", 0.99, 0.9972,
                                      "tests/test_e2e_viewport.py::test_viewport_preview_matches_the_bake", at_least=True),
    "e2e.pip_bpy": Claim("max difference ≤ 1e-4", 1e-4, None, "tests/test_e2e.py::test_blender_command_line_matches_pip_bpy"),
    # -- against Cycles
    "render.visibility": Claim("the camera bake is within 0.0011 RMSE of Cycles AO of that file", 0.002, 0.0011,
                               "tests/test_render_visibility.py::test_bake_matches_a_cycles_render_of_the_same_file"),
    "cycles.bake_semantics": Claim("each within 0.002 of h²/D² at 1024 samples, measured ≤ 2.7e-4", 0.002, 2.7e-4,
                                   "tests/test_cycles_semantics.py::test_the_ao_bake_is_binary_up_to_the_worlds_distance",
                                   SAMPLER),
    "cycles.pass_semantics": Claim("each within 0.002 of h²/D² at 1024 samples, measured ≤ 2.7e-4", 0.002, 2.7e-4,
                                   "tests/test_cycles_semantics.py::test_the_ao_pass_is_binary_up_to_the_distance",
                                   SAMPLER),
}

CLAIMS.update(_table_rows("cycles.camera", "tests/test_cycles_camera.py::test_matches_cycles", {
    "boxes.linear": ("| boxes | linear | 0.0009 | 0.0009 | 0.015 | 0.098 | +0.0000 |", 0.0011, 0.0009, 0.0000),
    "boxes.step": ("| boxes | step | 0.0011 | 0.0011 | 0.013 | 0.150 | -0.0000 |", 0.0013, 0.0011, 0.0000),
    "room.linear": ("| room | linear | 0.0024 | 0.0018 | 0.012 | 0.369 | +0.0000 |", 0.0028, 0.0024, 0.0000),
    "room.step": ("| room | step | 0.0018 | 0.0015 | 0.011 | 0.221 | -0.0000 |", 0.0021, 0.0018, 0.0000),
    "layers.linear": ("| layers | linear | 0.0009 | 0.0009 | 0.013 | 0.137 | -0.0000 |", 0.0011, 0.0009, 0.0000),
    "layers.step": ("| layers | step | 0.0010 | 0.0010 | 0.012 | 0.135 | +0.0000 |", 0.0012, 0.0010, 0.0000),
    "sibenik.linear": ("| sibenik | linear | 0.0063 | 0.0045 | 0.016 | 0.500 | +0.0000 |", 0.0073, 0.0063, 0.0000),
    "sibenik.step": ("| sibenik | step | 0.0058 | 0.0043 | 0.012 | 0.500 | -0.0001 |", 0.0067, 0.0058, 0.0001),
}, 0.001, ZERO_BIAS))
for _key, _trusted in {"boxes.linear": (0.0011, 0.0009), "boxes.step": (0.0013, 0.0011),
                       "room.linear": (0.0021, 0.0018), "room.step": (0.0018, 0.0015),
                       "layers.linear": (0.0011, 0.0009), "layers.step": (0.0012, 0.0010),
                       "sibenik.linear": (0.0052, 0.0045), "sibenik.step": (0.0050, 0.0043)}.items():
    CLAIMS[f"cycles.camera.{_key}.trusted"] = Claim(CLAIMS[f"cycles.camera.{_key}.rmse"].readme, *_trusted,
                                                    "tests/test_cycles_camera.py::test_matches_cycles")

REFEREE_TEST = "tests/test_cycles_camera.py::test_the_referee_backs_the_pixels_it_drops"
NOTHING_DROPPED = ("at most one pixel dropped, where we match the referee to rounding: the limit catches a "
                   "referee that starts dropping pixels where we disagree with it")
FROZEN = "computed from the committed referee arrays alone: the same number every run"
NOTHING_HALVED = ("no dropped pixel lies on a coincident face: the limit catches the twin rule halving a pixel "
                  "where Cycles is dark for another reason")
for _key, (_row, _dropped, _halved, _control, _control_aov) in {
    "boxes.linear": ("| boxes | linear | 0 | 0.0000 | 0.0000 | 0 | 0.0000 | 0.0030 | 0.0011 |", (0.005, 0.0, NOTHING_DROPPED),
                     (0.005, 0.0, NOTHING_HALVED), 0.0034, 0.0014),
    "boxes.step": ("| boxes | step | 0 | 0.0000 | 0.0000 | 0 | 0.0000 | 0.0039 | 0.0023 |", (0.005, 0.0, NOTHING_DROPPED),
                   (0.005, 0.0, NOTHING_HALVED), 0.0044, 0.0028),
    "room.linear": ("| room | linear | 3 | 0.0039 | 0.249 | 0 | 0.0000 | 0.0028 | 0.0020 |", (0.006, 0.0039, ""),
                    (0.005, 0.0, NOTHING_HALVED), 0.0032, 0.0025),
    "room.step": ("| room | step | 3 | 0.0009 | 0.224 | 0 | 0.0000 | 0.0050 | 0.0038 |", (0.0015, 0.0009, ""),
                  (0.005, 0.0, NOTHING_HALVED), 0.0056, 0.0046),
    "layers.linear": ("| layers | linear | 1 | 0.0000 | 0.289 | 0 | 0.0000 | 0.0026 | 0.0007 |", (0.005, 0.0, NOTHING_DROPPED),
                      (0.005, 0.0, NOTHING_HALVED), 0.0030, 0.0010),
    "layers.step": ("| layers | step | 1 | 0.0000 | 0.304 | 0 | 0.0000 | 0.0035 | 0.0017 |", (0.005, 0.0, NOTHING_DROPPED),
                    (0.005, 0.0, NOTHING_HALVED), 0.0040, 0.0021),
    "sibenik.linear": ("| sibenik | linear | 188 | 0.054 | 0.513 | 184 | 0.081 | 0.0073 | 0.0019 |", (0.062, 0.0544, ""),
                       (0.093, 0.0811, ""), 0.0084, 0.0024),
    "sibenik.step": ("| sibenik | step | 191 | 0.054 | 0.507 | 184 | 0.073 | 0.0077 | 0.0018 |", (0.062, 0.0539, ""),
                     (0.084, 0.0732, ""), 0.0089, 0.0023),
}.items():
    _measured = [float(v) for v in _row.strip("| ").split(" | ")[7:]]
    CLAIMS[f"cycles.camera.{_key}.dropped"] = Claim(_row, _dropped[0], _dropped[1], REFEREE_TEST, _dropped[2])
    CLAIMS[f"cycles.camera.{_key}.halved"] = Claim(_row, _halved[0], _halved[1], REFEREE_TEST, _halved[2])
    CLAIMS[f"cycles.camera.{_key}.control"] = Claim(_row, _control, _measured[0], REFEREE_TEST, FROZEN)
    CLAIMS[f"cycles.camera.{_key}.control_aov"] = Claim(_row, _control_aov, _measured[1], REFEREE_TEST)

CHECK_TEST = "tests/test_check_cycles.py::test_the_check_is_the_reference_view_up_to_its_noise"
ONE_PAIR = ("one 128-sample pair of Cycles renders: its noise-removed RMSE scatters by ±0.001 around "
            "AOV's error; the limit is the committed reference's error (0.0011 step, 0.0009 linear) plus "
            "0.0004–0.0005 of that scatter")
CLAIMS["check_cycles.boxes.step.rmse"] = Claim("step RMSE 0.0008 and linear 0.0011 with Cycles' noise",
                                               0.0016, 0.0008, CHECK_TEST, ONE_PAIR)
CLAIMS["check_cycles.boxes.linear.rmse"] = Claim("step RMSE 0.0008 and linear 0.0011 with Cycles' noise",
                                                 0.0013, 0.0011, CHECK_TEST, ONE_PAIR)
for _f in ("step", "linear"):
    CLAIMS[f"check_cycles.boxes.{_f}.bias"] = Claim("step RMSE 0.0008 and linear 0.0011 with Cycles' noise",
                                                    CLAIMS[f"cycles.camera.boxes.{_f}.bias"].limit, None, CHECK_TEST)

CLAIMS.update(_table_rows("bake.vertex", "tests/test_vertex_bake_blender.py::test_vertex_bake_against_cycles", {
    "boxes.step": ("| boxes | vertex Floor+BoxBase+BoxLarge | step | 2417 | 0.0004 | 0.0030 | 0.0058 | -0.0000 |", 0.0008, 0.0004, 0.0000),
    "boxes.linear": ("| boxes | vertex Floor+BoxBase+BoxLarge | linear | 2417 | 0.0011 | 0.0055 | 0.0137 | -0.0000 |", 0.0014, 0.0011, 0.0000),
    "room.step": ("| room | vertex Floor+WallBack+TableTop | step | 2218 | 0.0014 | 0.0074 | 0.0154 | -0.0001 |", 0.0018, 0.0014, 0.0001),
    "room.linear": ("| room | vertex Floor+WallBack+TableTop | linear | 2218 | 0.0019 | 0.0089 | 0.0140 | +0.0005 |", 0.0024, 0.0019, 0.0005),
    "bunny.step": ("| bunny | vertex Floor | step | 2401 | 0.0011 | 0.0060 | 0.0219 | -0.0000 |", 0.0015, 0.0011, 0.0000),
    "bunny.linear": ("| bunny | vertex Floor | linear | 2401 | 0.0022 | 0.0102 | 0.0344 | +0.0000 |", 0.0027, 0.0022, 0.0000),
}, 0.0004, ZERO_BIAS))
CLAIMS["bake.vertex.room.linear.bias"] = Claim(CLAIMS["bake.vertex.room.linear.rmse"].readme, 0.0008, 0.0005,
                                               "tests/test_vertex_bake_blender.py::test_vertex_bake_against_cycles")
CLAIMS.update(_table_rows("bake.texture", "tests/test_texture_bake_blender.py::test_texture_bake_against_cycles", {
    "boxes.step": ("| boxes | texture 128² S=1 | step | 16384 | 0.0082 | 0.0056 | 0.3164 | +0.0001 |", 0.0097, 0.0082, 0.0001),
    "boxes.linear": ("| boxes | texture 128² S=1 | linear | 16384 | 0.0083 | 0.0088 | 0.3171 | +0.0001 |", 0.0098, 0.0083, 0.0001),
    "room.step": ("| room | texture 128² S=1 | step | 16384 | 0.0041 | 0.0081 | 0.1768 | -0.0001 |", 0.0050, 0.0041, 0.0001),
    "room.linear": ("| room | texture 128² S=1 | linear | 16384 | 0.0049 | 0.0106 | 0.1804 | -0.0001 |", 0.0058, 0.0049, 0.0001),
    "bunny.step": ("| bunny | texture 128² S=1 | step | 16384 | 0.0027 | 0.0106 | 0.1187 | +0.0000 |", 0.0033, 0.0027, 0.0000),
    "bunny.linear": ("| bunny | texture 128² S=1 | linear | 16384 | 0.0030 | 0.0124 | 0.1249 | +0.0000 |", 0.0036, 0.0030, 0.0000),
}, 0.0005, ZERO_BIAS))

_UNTUNED = {"teapot": ("6,322 | 0.5", 0.0008, 0.0009), "suzanne": ("970 | 0.3", 0.0020, 0.0020),
            "tudorhouse": ("965 | 150", 0.0042, 0.0039), "cornell": ("138 | 2", 0.0006, 0.0007),
            "sponza_ivy": ("15,141 | 0.3", 0.0018, 0.0015)}
for _scene, (_cells, _linear, _step) in _UNTUNED.items():
    for _f, _rmse in (("linear", _linear), ("step", _step)):
        CLAIMS[f"untuned.{_scene}.{_f}.rmse"] = Claim(f"| {_scene} | {_cells} | {_f} | {_rmse:.4f} |",
                                                      round(1.15 * _rmse + 0.0002, 4), _rmse,
                                                      "tests/test_untuned.py::test_untuned_scene_matches_cycles")
CLAIMS["untuned.parts"] = Claim("split into loose parts the default is within 0.0000–0.0001 of the joined scene",
                                0.001, 0.0001,
                                "tests/test_untuned.py::test_untuned_scene_split_into_loose_parts_bakes_as_joined",
                                "under the 0.0017 Suzanne had while its depth buffer fought (a few pixels "
                                "of 38,000), so that the test tells those from none; the issue's bound is 0.005")


_ALPHA = "an alpha-textured leaf card and a clipped fence"
for _scene, _f, _limit, _measured in (("leaf_card", "step", 0.025, 0.0156), ("leaf_card", "linear", 0.012, 0.0064),
                                      ("fence", "step", 0.008, 0.0041), ("fence", "linear", 0.007, 0.0035)):
    CLAIMS[f"alpha.cycles.{_scene}.{_f}"] = Claim(_ALPHA, _limit, _measured,
                                                 "tests/test_alpha_cycles.py::test_alpha_masked_against_cycles")

def limit(key: str) -> float:
    return CLAIMS[key].limit


def group(prefix: str) -> dict[str, float]:
    """{rest of the key: limit} of every claim under ``prefix`` (a table's rows)."""
    return {k[len(prefix) + 1:]: c.limit for k, c in CLAIMS.items() if k.startswith(prefix + ".")}


def table() -> str:
    """docs/CLAIMS.md."""
    lines = ["# Claims and their tests", "",
             "Generated from `tests/claims.py` (`.venv/bin/python tests/claims.py > docs/CLAIMS.md`; "
             "`tests/test_claims.py` keeps the two and the README in step). Each README number a test "
             "asserts: the README's words, the last measurement, what the test asserts, and the test.",
             "", "| claim | README says | measured | test asserts | test | why the headroom |",
             "| --- | --- | ---: | ---: | --- | --- |"]
    for key, c in CLAIMS.items():
        words = c.readme.replace("|", "\\|")
        measured = "–" if c.measured is None else f"{c.measured:.3g}"
        bound = ("≥ " if c.at_least else "≤ ") + f"{c.limit:.3g}"
        lines.append(f"| `{key}` | {words} | {measured} | {bound} | `{c.test}` | {c.note} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(table(), end="")
