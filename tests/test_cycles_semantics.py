"""What Cycles computes, measured in pytest (tests/references/README.md, "Semantics"): the AO pass
and the AO bake on a floor under a ceiling at h = 1 against the closed form h²/D² of binary
cosine-weighted visibility, both faces of a one-sided ceiling occluding, and the hemisphere about
the shading (custom) normal against a Monte Carlo prediction (tests/cycles_reference.py:
_mc_tilted), far from the geometric normal's 0.25 and the below-surface rejection's 0.314. The
truths every Cycles reference of the suite is compared under."""
import importlib.util
from pathlib import Path

import pytest

import claims
import needs

bpy = needs.module("bpy")

import cycles_reference  # noqa: E402

HERE = Path(__file__).resolve().parent
# 8×8 pixels × 1024 spp (pass) and 9 vertices × 4 corners × 1024 samples (bake) of a binary
# visibility with p ≈ 0.25–0.46, by Cycles' seeded quasi-Monte-Carlo sampler (measured ≤ 2.7e-4 off);
# every alternative rule is 0.06 or more away
NOISE = claims.limit("cycles.bake_semantics")
assert NOISE == claims.limit("cycles.pass_semantics")


@pytest.fixture(scope="module")
def camera_pass():
    values = cycles_reference.verify_semantics(samples=1024, verbose=False)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return values


@pytest.fixture(scope="module")
def bake():
    spec = importlib.util.spec_from_file_location("make_cycles_bake_refs", HERE / "references" / "make_cycles_bake_refs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    values = module.semantics(samples=1024)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return values


@pytest.mark.parametrize("distance", [0.5, 1.5, 2.0, 3.0])
def test_the_ao_pass_is_binary_up_to_the_distance(camera_pass, distance):
    measured, predicted = camera_pass[f"a_D{distance}"]
    assert abs(measured - predicted) <= NOISE, (measured, predicted)


def test_the_ao_pass_follows_the_shading_normal(camera_pass):
    key = "b_tilt45_D2 (measured, shading-N prediction, shading-N with Ng rejection, geometric-N)"
    measured, shading, rejecting, geometric = camera_pass[key]
    assert abs(measured - shading) <= NOISE, camera_pass[key]
    assert abs(measured - rejecting) > 0.05 and abs(measured - geometric) > 0.05


def test_both_faces_occlude_in_the_ao_pass(camera_pass):
    for key in ("c_ceiling_backface_D2", "c_receiver_backface_D2"):
        measured, predicted = camera_pass[key]
        assert abs(measured - predicted) <= NOISE, (key, measured)


def test_background_and_settings_that_change_nothing(camera_pass):
    for key in ("d_background (ao, alpha), transparent film", "d_background (ao, alpha), opaque film"):
        assert camera_pass[key][0] == 0.0, (key, camera_pass[key])
    assert camera_pass["d_background (ao, alpha), transparent film"][1] == 0.0
    plain = camera_pass["a_D2.0"][0]
    assert abs(camera_pass["bounces12_D2"] - plain) <= NOISE
    assert abs(camera_pass["own_materials_D2"] - plain) <= NOISE
    rows = camera_pass["orientation_alpha_rows"]
    assert rows[0] > 0.99 and rows[-1] < 0.01       # row 0 is the top of the image


@pytest.mark.parametrize("distance", [0.5, 1.5, 2.0, 3.0])
def test_the_ao_bake_is_binary_up_to_the_worlds_distance(bake, distance):
    measured, predicted = bake[f"binary_D{distance}"]
    assert abs(measured - predicted) <= NOISE, (measured, predicted)


def test_both_faces_occlude_in_the_ao_bake(bake):
    measured, predicted = bake["ceiling_back_face_D2"]
    assert abs(measured - predicted) <= NOISE, (measured, predicted)


def test_the_ao_bake_follows_the_corners_shading_normal(bake):
    measured, shading = bake["shading_normal_D2"]
    assert abs(measured - shading) <= NOISE, (measured, shading)
    assert abs(measured - 0.25) > 0.05 and abs(measured - cycles_reference._mc_tilted(45.0, 1.0, 2.0, reject_below=True)) > 0.05
