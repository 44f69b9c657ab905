#!/usr/bin/env bash
# Sets up .venv at the repository root with the pinned packages, and the system GL libraries
# (Mesa's EGL + llvmpipe) where they are missing. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1' || ! ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "setup: installing libegl1 libgl1-mesa-dri (Mesa EGL + llvmpipe)"
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libgl1-mesa-dri >/dev/null
    else
        echo "setup: warning: libEGL or Mesa's DRI drivers are missing; install libegl1 and libgl1-mesa-dri" >&2
    fi
fi

# Node runs the Flamenco job compiler's test (tests/test_farm.py)
if ! command -v node >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "setup: installing nodejs (for the Flamenco job type's test)"
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends nodejs >/dev/null
    else
        echo "setup: warning: node is missing; install nodejs for tests/test_farm.py" >&2
    fi
fi

PY=${AOV_PYTHON:-}
if [ -z "$PY" ]; then
    for candidate in python3.11 /usr/bin/python3.11; do
        if command -v "$candidate" >/dev/null 2>&1; then PY=$candidate; break; fi
    done
fi
if [ -z "$PY" ]; then
    echo "setup: Python 3.11 is required (bpy 4.5 LTS is built for it); set AOV_PYTHON" >&2
    exit 1
fi
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c 'import sys; assert sys.version_info[:2] == (3, 11)' 2>/dev/null; then
    rm -rf .venv
    "$PY" -m venv .venv
fi
if ! .venv/bin/python -m pip install -q --disable-pip-version-check -r requirements.txt; then
    echo "setup: pip install failed" >&2
    exit 1
fi
echo "setup: ready ($(.venv/bin/python -c 'import bpy; print("bpy", bpy.app.version_string)' 2>/dev/null | tail -1))"
