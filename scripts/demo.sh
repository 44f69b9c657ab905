#!/usr/bin/env bash
# Set up, bake the bundled boxes sample to out/ (EXR + PNG preview), and print the time and the
# error against the committed Cycles reference of the same view.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
mkdir -p out
for falloff in linear step; do
    .venv/bin/python -m aov_addon bake sample_blends/boxes.blend --target camera --delta 1.0 \
        --falloff "$falloff" --out "out/boxes_$falloff.exr" --preview "out/boxes_$falloff.png" | tail -n 1 > "out/boxes_$falloff.json"
    .venv/bin/python scripts/compare_cycles.py "out/boxes_$falloff.exr" tests/references/cycles_boxes.npz \
        --falloff "$falloff" --report "out/boxes_$falloff.json"
done
