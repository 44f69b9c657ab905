#!/usr/bin/env bash
# Set up and run the tests (what CI runs): the fast suite first, then the end-to-end suite in a real
# Blender (marker e2e; it sets up its own Debian chroot, and skips itself where not root).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python -m pytest -q tests -m "not e2e" "$@"
exec .venv/bin/python -m pytest -q tests -m e2e "$@"
