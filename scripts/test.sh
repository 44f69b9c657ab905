#!/usr/bin/env bash
# Set up and run the tests (what CI runs): the fast suite first, then the end-to-end suite in a real
# Blender 4.3 (marker e2e; it sets up its own Debian chroot, and skips itself where not root), then
# the Blender-layer tests again on the latest pip bpy 5.x (Python 3.13, .venv313).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python -m pytest -q tests -m "not e2e and not slow" "$@"
.venv/bin/python -m pytest -q tests -m e2e "$@"
bash scripts/setup_venv313.sh
exec .venv313/bin/python -m pytest -q tests/test_addon.py tests/test_extract.py tests/test_batch.py
