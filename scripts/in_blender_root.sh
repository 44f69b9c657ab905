#!/usr/bin/env bash
# Run a command inside the Blender root (scripts/blender_root.sh) with /proc and /dev mounted and
# the repository bound at the same path, then unmount exactly what this call mounted.
#   bash scripts/in_blender_root.sh blender -b --version
# AOV_BIND="DIR ..." binds more host folders (same path inside); AOV_HOME sets HOME inside
# (a fresh one keeps the tests' Blender preferences and extensions apart). Needs root.
set -euo pipefail
REPO=$(cd "$(dirname "$0")/.." && pwd)
ROOT=$(bash "$REPO/scripts/blender_root.sh" | tail -1)
# in a private mount namespace: calls that overlap never see each other's mounts, and a call that
# is killed leaves none behind (the namespace goes with its last process)
if [ -z "${AOV_MOUNT_NS:-}" ]; then
    exec env AOV_MOUNT_NS=1 unshare --mount --propagation private bash "$0" "$@"
fi
mounted=()
cleanup() {
    local i
    for (( i=${#mounted[@]}-1; i>=0; i-- )); do umount "${mounted[$i]}" || echo "in_blender_root: could not unmount ${mounted[$i]}" >&2; done
}
trap cleanup EXIT
bind() {  # always a layer of our own (calls may overlap), removed by this call's cleanup
    mkdir -p "$ROOT$1"
    mount --bind "$1" "$ROOT$1"
    mounted+=("$ROOT$1")
}
bind /proc
bind /dev
bind "$REPO"
for extra in ${AOV_BIND:-}; do bind "$extra"; done
status=0
chroot "$ROOT" env -i ${AOV_BLENDER_SUITE:+AOV_BLENDER_SUITE=$AOV_BLENDER_SUITE} HOME=${AOV_HOME:-/root} PATH=/usr/local/bin:/usr/bin:/bin LANG=C.UTF-8 \
    ${DISPLAY:+DISPLAY=$DISPLAY} ${AOV_GL_BACKEND:+AOV_GL_BACKEND=$AOV_GL_BACKEND} \
    ${AOV_GPU_ATOMICS:+AOV_GPU_ATOMICS=$AOV_GPU_ATOMICS} \
    sh -c 'cd "$0" && exec "$@"' "$PWD" "$@" || status=$?
exit $status
