#!/usr/bin/env bash
# Set up and run the tests (what CI runs): the fast suite first, then once more with bpy hidden
# (every test passes or skips), then the end-to-end suite in real Blenders (marker e2e: Debian
# trixie's 4.3 and sid's 5.2, each in a chroot it sets up), then the Blender-layer tests again on
# the latest pip bpy 5.x (Python 3.13, .venv313). AOV_STRICT=1: a test whose input is missing (a
# shared scene, bpy, root, a reference) fails instead of skipping (tests/needs.py); every skip
# that remains is listed at the end. AOV_STRICT=0 bash scripts/test.sh skips instead.
set -euo pipefail
cd "$(dirname "$0")/.."
export AOV_STRICT="${AOV_STRICT:-1}"
mkdir -p build
export AOV_SKIPPED_LOG="$PWD/build/skipped.txt"
: > "$AOV_SKIPPED_LOG"
summary() {
    local n
    n=$(wc -l < "$AOV_SKIPPED_LOG")
    echo "== skipped: $n test(s) (AOV_STRICT=$AOV_STRICT)"
    sed 's/^/   /' "$AOV_SKIPPED_LOG"
}
trap summary EXIT
bash scripts/setup.sh
.venv/bin/python -m pytest -q tests -m "not e2e and not slow" "$@"
echo "== the fast suite again without bpy (tests/without_bpy): every test passes or skips"
AOV_STRICT=0 AOV_SKIPPED_LOG="" PYTHONPATH=tests/without_bpy \
    .venv/bin/python -m pytest -q tests -m "not e2e and not slow" -p no:cacheprovider "$@"
.venv/bin/python -m pytest -q tests -m e2e "$@"
bash scripts/setup_venv313.sh
.venv313/bin/python -m pytest -q tests/test_addon.py tests/test_extract.py tests/test_batch.py tests/test_gpu_path.py "$@"
