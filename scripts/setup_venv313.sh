#!/usr/bin/env bash
# A second virtual environment, .venv313, with the latest pip bpy 5.x (Python 3.13), so that the
# Blender-layer tests also run on Blender 5 (tests/test_addon.py, test_extract.py, test_batch.py):
#   bash scripts/setup_venv313.sh && .venv313/bin/python -m pytest -q tests/test_addon.py
# OpenImageIO is not installed from PyPI here on purpose: the add-on finds Blender's bundled copy
# through bpy.utils.expose_bundled_modules(), as it must inside Blender 5. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${AOV_PYTHON313:-}
if [ -z "$PY" ]; then
    for candidate in python3.13 /usr/bin/python3.13 "$HOME/.pyenv/versions/3.13.0/bin/python3.13"; do
        if command -v "$candidate" >/dev/null 2>&1 && "$candidate" -c 'import sys; assert sys.version_info[:2] == (3, 13)' 2>/dev/null; then
            PY=$candidate; break
        fi
    done
fi
if [ -z "$PY" ]; then
    echo "setup_venv313: Python 3.13 is required (bpy 5.x is built for it); set AOV_PYTHON313" >&2
    exit 1
fi
if [ ! -x .venv313/bin/python ] || ! .venv313/bin/python -c 'import sys; assert sys.version_info[:2] == (3, 13)' 2>/dev/null; then
    rm -rf .venv313
    "$PY" -m venv .venv313
fi
.venv313/bin/python -m pip install -q --disable-pip-version-check "bpy>=5,<6" "numpy>=2" \
    "moderngl==5.13.0" "glcontext==3.1.0" "pytest==9.2.0" "zstandard"
echo "setup_venv313: ready ($(.venv313/bin/python -c 'import bpy; print("bpy", bpy.app.version_string)' 2>/dev/null | tail -1))"
