#!/usr/bin/env bash
# Build a local stand-in for the official `python:3.11-slim` image from Debian bookworm with
# debootstrap and `podman import`, for machines that cannot pull from a container registry.
#
#   deploy/base-image.sh            # builds localhost/python:3.11-slim unless it already exists
#   deploy/base-image.sh --force    # rebuild it
#
# The image provides what deploy/Dockerfile relies on from the official one: `python3.11`, `python`,
# `python3`, `pip` (no PEP 668 "externally managed" marker, like the official image), the venv module,
# CA certificates and tini, as root with /bin/sh. Debian bookworm's python3 is CPython 3.11.
# Environment: PFNN_DEBIAN_MIRROR (default http://deb.debian.org/debian), PFNN_BASE_IMAGE,
# and the podman settings of deploy/podman-env.sh.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
# shellcheck source=podman-env.sh
. "$here/podman-env.sh"

image=${PFNN_BASE_IMAGE:-localhost/python:3.11-slim}
mirror=${PFNN_DEBIAN_MIRROR:-http://deb.debian.org/debian}
force=0
[ "${1:-}" = --force ] && force=1

setup_podman
if [ $force = 0 ] && podman image exists "$image"; then
    log "base image $image already present (use --force to rebuild)"
    exit 0
fi
need_tools debootstrap:debootstrap

start=$(date +%s)
rootfs=$(mktemp -d /var/tmp/pfnn-rootfs.XXXXXX)
trap 'rm -rf "$rootfs"' EXIT
log "debootstrap bookworm (minbase + python3.11) into $rootfs from $mirror"
timeout "${PFNN_DEBOOTSTRAP_TIMEOUT:-900}" debootstrap --variant=minbase \
    --include=passwd,python3.11,python3,python3-pip,python3-venv,python-is-python3,ca-certificates,tini \
    bookworm "$rootfs" "$mirror" > "$rootfs.log" 2>&1 || { tail -30 "$rootfs.log" >&2; die "debootstrap failed (log: $rootfs.log)"; }
rm -f "$rootfs.log"

log "trimming the root filesystem"
# Like the official image: pip may install into the interpreter; nothing cached; no docs.
rm -f "$rootfs"/usr/lib/python3*/EXTERNALLY-MANAGED
chroot "$rootfs" apt-get clean
rm -rf "$rootfs"/var/lib/apt/lists/* "$rootfs"/var/cache/apt/*.bin "$rootfs"/var/log/*.log \
       "$rootfs"/usr/share/doc/* "$rootfs"/usr/share/man/* "$rootfs"/usr/share/info/* \
       "$rootfs"/usr/share/locale/* "$rootfs"/tmp/* "$rootfs"/root/.cache
# Same apt sources as the host's Debian mirror, so `apt-get install` in a Dockerfile stage works.
printf 'deb %s bookworm main\ndeb %s bookworm-updates main\n' "$mirror" "$mirror" > "$rootfs/etc/apt/sources.list"
# Ask the image itself, not the host, whether it is what the Dockerfile expects.
versions=$(chroot "$rootfs" /bin/sh -c 'python3.11 --version && python --version && pip --version && python -m venv --help >/dev/null && test -x /usr/bin/tini && command -v useradd' 2>&1) \
    || { printf '%s\n' "$versions" >&2; die "the bootstrapped root filesystem lacks python3.11/python/pip/venv/tini/useradd"; }
log "  $(printf '%s' "$versions" | head -1), $(printf '%s' "$versions" | sed -n 3p | cut -d' ' -f1-2)"

log "importing as $image"
tar -C "$rootfs" --numeric-owner -cf - . | podman import \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'ENV LANG=C.UTF-8' \
    --change 'CMD ["python3"]' \
    - "$image" >/dev/null 2>"$rootfs.import.log" || { cat "$rootfs.import.log" >&2; die "podman import failed"; }
rm -f "$rootfs.import.log"
podman tag "$image" docker.io/library/python:3.11-slim
log "base image $image ready in $(( $(date +%s) - start ))s ($(podman image inspect --format '{{.Size}}' "$image" | awk '{printf "%.0f MB", $1/1e6}'))"
