#!/usr/bin/env bash
# Build the installable extension zips with Blender's own `extension build`, then check each with
# `extension validate`. Blender picks an extension's wheels by platform only, so there is one zip
# per Python line, each with moderngl and glcontext for Linux x86_64, Windows x86_64 and macOS
# (arm64, x86_64):
#   dist/aov-VERSION-python3.11.zip   Blender 4.2 – 5.0's own builds (blender_version_max = 5.1.0)
#   dist/aov-VERSION-python3.13.zip   Blender 5.1 and later, and distribution builds on 3.13 (Debian 13's 4.3)
#   dist/aov-VERSION-python3.14.zip   distribution builds on 3.14 (Debian sid's 5.2); no macOS x86_64
#                                     (moderngl has no cp314 wheel there)
#   dist/aov-VERSION-gpu.zip          no wheels, any Python and platform: Blender 5.2 and later, which
#                                     bakes on its own gpu module (also in background: gpu.init())
# Options (for distribution builds of Blender that run the system's Python, such as Debian's 4.3
# with Python 3.13, which the end-to-end tests use):
#   --python X.Y --blender-min A.B.C [--blender-max A.B.C]   build that one zip instead
#                                                            (--python none: the wheel-free one)
#   --out DIR                                                where zips go (default dist/)
# Blender: $BLENDER, else `blender` on PATH, else the pip bpy's bundled copy of the same command
# (bl_pkg's `extension` handler, what `blender --command extension` runs). Prints the zips' paths.
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD

OUT=dist
CUSTOM_PY="" CUSTOM_MIN="" CUSTOM_MAX=""
while [ $# -gt 0 ]; do
    case "$1" in
        --python) CUSTOM_PY=$2; shift 2 ;;
        --blender-min) CUSTOM_MIN=$2; shift 2 ;;
        --blender-max) CUSTOM_MAX=$2; shift 2 ;;
        --out) OUT=$2; shift 2 ;;
        *) echo "build_extension: unknown argument $1" >&2; exit 2 ;;
    esac
done
if [ -n "$CUSTOM_PY" ] && [ -z "$CUSTOM_MIN" ]; then
    echo "build_extension: --python needs --blender-min" >&2; exit 2
fi

[ -x .venv/bin/python ] || bash scripts/setup.sh >&2

# wheel pins: the engine's (requirements.txt); macOS x86_64 has wheels only up to these
MODERNGL=5.13.0 GLCONTEXT=3.1.0
MODERNGL_MAC_X64=5.12.0 GLCONTEXT_MAC_X64=3.0.0
PLATFORMS=("manylinux2014_x86_64:linux-x64" "win_amd64:windows-x64" "macosx_11_0_arm64:macos-arm64"
           "macosx_10_13_x86_64:macos-x64")

run_extension() {
    if [ -n "${BLENDER:-}" ]; then
        "$BLENDER" --factory-startup --command extension "$@"
    elif command -v blender >/dev/null 2>&1; then
        blender --factory-startup --command extension "$@"
    else
        .venv/bin/python - "$@" <<'PY'
import sys
import bpy  # noqa: F401  (puts Blender's scripts on the path)
from bl_pkg.bl_extension_cli import cli_extension_handler
sys.exit(cli_extension_handler(sys.argv[1:]))
PY
    fi
}

fetch_wheels() {  # fetch_wheels PY DEST: the wheels of one Python line, cached in build/wheels;
    # prints the Blender platforms it found wheels for. A platform with no wheel for this Python
    # (macOS x86_64 for 3.14: moderngl's last wheels there are 5.12.0 for 3.13) is left out, said on
    # stderr, and the zip does not list it.
    local py=$1 dest=$2 cache="build/wheels/py${1/./}" entry plat mgl glc
    mkdir -p "$cache" "$dest"
    for entry in "${PLATFORMS[@]}"; do
        plat=${entry%%:*}
        mgl=$MODERNGL glc=$GLCONTEXT
        if [ "$plat" = macosx_10_13_x86_64 ]; then mgl=$MODERNGL_MAC_X64 glc=$GLCONTEXT_MAC_X64; fi
        if [ "$plat" = macosx_10_13_x86_64 ] && [ "$py" != 3.11 ] && [ "$py" != 3.13 ]; then
            mgl=$MODERNGL glc=$GLCONTEXT    # the newest pins, in case they ever get such a wheel
        fi
        if ! .venv/bin/python -m pip download -q --disable-pip-version-check --only-binary=:all: --no-deps \
                --platform "$plat" --python-version "$py" --implementation cp --abi "cp${py/./}" \
                -d "$cache/$plat" "moderngl==$mgl" "glcontext==$glc" >/dev/null 2>&1; then
            echo "build_extension: no moderngl $mgl / glcontext $glc wheel for Python $py on ${entry#*:}: that platform is left out of this zip" >&2
            continue
        fi
        cp "$cache/$plat"/*.whl "$dest/"
        echo "${entry#*:}"
    done
}

build_line() {  # build_line PY MIN MAX NAME (PY "none": no wheels, every platform)
    local py=$1 min=$2 max=$3 name=$4 stage="build/extension/$4"
    rm -rf "$stage"
    mkdir -p "$stage"
    cp -r __init__.py blender_manifest.toml aov_addon shaders "$stage/"
    find "$stage" -name __pycache__ -type d -prune -exec rm -rf {} +
    local platforms=""
    mkdir -p "$stage/wheels"
    if [ "$py" != none ]; then
        platforms=$(fetch_wheels "$py" "$stage/wheels" | paste -sd, -)
    fi
    .venv/bin/python - "$stage/blender_manifest.toml" "$min" "$max" "$platforms" <<'PY'
import os, re, sys
path, vmin, vmax, platforms = sys.argv[1:5]
text = open(path, encoding="utf-8").read()
text = re.sub(r'(?m)^blender_version_min = .*$', f'blender_version_min = "{vmin}"', text)
text = re.sub(r'(?m)^blender_version_max = .*\n', "", text)
extra = f'blender_version_max = "{vmax}"\n' if vmax else ""
wheels = sorted(os.listdir(os.path.join(os.path.dirname(path), "wheels")))
if platforms:  # else: no wheels, every platform (the gpu-module zip)
    extra += "platforms = [" + ", ".join(f"\"{p}\"" for p in platforms.split(",")) + "]\n"
    extra += "wheels = [\n" + "".join(f'  "./wheels/{w}",\n' for w in wheels) + "]\n"
text = text.replace('\nlicense = ', "\n" + extra + "\nlicense = ", 1)
open(path, "w", encoding="utf-8").write(text)
PY
    mkdir -p "$OUT"
    local zip
    zip="$(cd "$OUT" && pwd)/$name.zip"
    rm -f "$zip"
    run_extension build --source-dir "$stage" --output-filepath "$zip" >&2
    run_extension validate "$zip" >&2
    echo "$zip"
}

VERSION=$(sed -n 's/^version = "\(.*\)"/\1/p' blender_manifest.toml)
if [ -n "$CUSTOM_PY" ]; then
    if [ "$CUSTOM_PY" = none ]; then name="aov-$VERSION-gpu-blender$CUSTOM_MIN"; else name="aov-$VERSION-python$CUSTOM_PY-blender$CUSTOM_MIN"; fi
    build_line "$CUSTOM_PY" "$CUSTOM_MIN" "$CUSTOM_MAX" "$name"
else
    build_line 3.11 4.2.0 5.1.0 "aov-$VERSION-python3.11"
    build_line 3.13 4.2.0 "" "aov-$VERSION-python3.13"
    build_line 3.14 4.2.0 "" "aov-$VERSION-python3.14"
    build_line none 5.2.0 "" "aov-$VERSION-gpu"
fi
