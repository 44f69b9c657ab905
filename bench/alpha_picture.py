"""The picture of alpha-masked occluders for the docs: the leaf card and the clipped fence of
tests/alpha_scenes.py, step falloff at 128², each as AOV bakes it with the material's alpha, as it
would bake the cards taken as opaque, and Cycles AO (the scenes' materials, a transparent bounce
limit; 1024 samples), left to right, the leaf above the fence.

    .venv/bin/python bench/alpha_picture.py   (writes docs/alpha_cards.png)
"""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import bpy  # noqa: E402

import alpha_scenes  # noqa: E402
import cycles_reference as cr  # noqa: E402
from aov_addon.blender.extract import camera_params, extract_soup  # noqa: E402
from aov_addon.core.camera_pass import CameraPassRenderer  # noqa: E402
from aov_addon.core.image_io import write_png  # noqa: E402
from aov_addon.core.settings import BakeSettings  # noqa: E402

SIZE = 128


def main() -> int:
    renderer = CameraPassRenderer()
    rows = []
    for build in (alpha_scenes.leaf_card, alpha_scenes.fence):
        build(resolution=SIZE)
        bpy.context.view_layer.update()
        soup = extract_soup(bpy.context.evaluated_depsgraph_get())
        cam = camera_params(bpy.context.scene)
        settings = BakeSettings(alpha_scenes.AO_DISTANCE, "step")
        masked = renderer.render(soup, cam, settings).accessibility
        opaque = renderer.render(dataclasses.replace(soup, alpha=None), cam, settings).accessibility
        cycles, covered = cr.render_ao(distance=alpha_scenes.AO_DISTANCE, samples=1024, seed=1,
                                       override_materials=False, return_alpha=True)
        cycles = np.where(covered > 0.5, cycles, 1.0)   # no geometry: white, as AOV leaves it
        gap = np.ones((SIZE, 4), np.float32)
        rows.append(np.concatenate([masked, gap, opaque, gap, cycles], axis=1))
    image = np.concatenate([rows[0], np.ones((4, rows[0].shape[1]), np.float32), rows[1]], axis=0)
    rgba = np.concatenate([np.repeat(image[..., None], 3, axis=2), np.ones(image.shape + (1,), np.float32)], axis=2)
    write_png(ROOT / "docs" / "alpha_cards.png", rgba)
    print("docs/alpha_cards.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
