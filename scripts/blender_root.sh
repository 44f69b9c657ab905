#!/usr/bin/env bash
# A real Blender for the end-to-end tests: Debian trixie's blender (4.3, Python 3.13) in a chroot,
# or with AOV_BLENDER_SUITE=sid Debian sid's (5.2, Python 3.14), plus Xvfb and xwd on the host for
# its GUI. Idempotent: the root is cached outside the repository (AOV_BLENDER_ROOT, default
# /var/cache/aov-blender-root, or /var/cache/aov-blender-root-sid) and reused once complete.
# Prints the root's path on its last line. Needs root (debootstrap, chroot).
set -euo pipefail
SUITE=${AOV_BLENDER_SUITE:-trixie}
if [ "$SUITE" = trixie ]; then
    ROOT=${AOV_BLENDER_ROOT:-/var/cache/aov-blender-root}
else
    ROOT=${AOV_BLENDER_ROOT:-/var/cache/aov-blender-root-$SUITE}
fi
STAMP="$ROOT/.aov-ready-2"  # its number grows with the package list: a cached root installs the new ones
log() { echo "blender_root: $*" >&2; }

if [ "$(id -u)" != 0 ]; then
    log "needs root (debootstrap and chroot)"; exit 1
fi
need=()
for tool in debootstrap:debootstrap Xvfb:xvfb xwd:x11-apps; do
    command -v "${tool%%:*}" >/dev/null 2>&1 || need+=("${tool#*:}")
done
if [ ${#need[@]} -gt 0 ]; then
    log "installing ${need[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi

# mount what apt and Blender need inside the root; unmount exactly what this script mounted
mounted=()
cleanup() {
    local i
    for (( i=${#mounted[@]}-1; i>=0; i-- )); do umount "${mounted[$i]}" || log "could not unmount ${mounted[$i]}"; done
}
trap cleanup EXIT
bind() {  # bind SRC DEST unless DEST is already a mount point
    mkdir -p "$2"
    if ! mountpoint -q "$2"; then mount --bind "$1" "$2"; mounted+=("$2"); fi
}

# sid's Blender 5.2 imports cattrs and requests when its extension manager registers, without
# depending on them
# depending on them; mesa-vulkan-drivers (lavapipe) for its Vulkan backend (--gpu-backend vulkan)
EXTRA=""
[ "$SUITE" = trixie ] || EXTRA="python3-cattr python3-requests python3-urllib3 mesa-vulkan-drivers"

if [ ! -f "$STAMP" ]; then
    if [ ! -x "$ROOT/usr/bin/apt-get" ]; then
        log "debootstrap $SUITE into $ROOT (about a minute)"
        rm -rf "$ROOT"
        mkdir -p "$(dirname "$ROOT")"
        rm -rf "$ROOT.partial"
        debootstrap --variant=minbase "$SUITE" "$ROOT.partial" >&2
        mv "$ROOT.partial" "$ROOT"
    fi
    bind /proc "$ROOT/proc"
    bind /dev "$ROOT/dev"
    cp /etc/resolv.conf "$ROOT/etc/resolv.conf" 2>/dev/null || true
    [ -e "$ROOT/etc/mtab" ] || ln -s /proc/self/mounts "$ROOT/etc/mtab"
    log "installing blender python3-numpy in the root"
    # a mirror's snapshot of sid may be past its Release file's Valid-Until date: accept it
    apt=(apt-get -o Acquire::Check-Valid-Until=false)
    chroot "$ROOT" env DEBIAN_FRONTEND=noninteractive "${apt[@]}" update -qq >&2
    chroot "$ROOT" env DEBIAN_FRONTEND=noninteractive "${apt[@]}" install -y -qq --no-install-recommends \
        blender python3-numpy libegl1 libgl1 libgl1-mesa-dri libopengl0 $EXTRA >&2
    chroot "$ROOT" apt-get clean
    chroot "$ROOT" blender --version | head -1 >&2
    touch "$STAMP"
fi
echo "$ROOT"
