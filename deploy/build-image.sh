#!/usr/bin/env bash
# Build the service image with podman on a machine that cannot pull base images (see deploy/README.md).
#
#   deploy/build-image.sh [IMAGE]      # default IMAGE: localhost/pfnn-locomotion:dev
#
# Makes the local python:3.11-slim first when it is missing (deploy/base-image.sh), then builds
# deploy/Dockerfile with the repository as context, the host network, and the host's pip trust and index
# settings passed in for the build only (package downloads here go through a proxy with its own CA).
# Environment: PFNN_BUILD_CONTEXT (default: the repository root), PFNN_BASE_IMAGE, PFNN_BUILD_TIMEOUT
# (seconds, default 1500), and podman-env.sh's.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
# shellcheck source=podman-env.sh
. "$here/podman-env.sh"

image=${1:-localhost/pfnn-locomotion:dev}
context=${PFNN_BUILD_CONTEXT:-$(cd "$here/.." && pwd)}
base=${PFNN_BASE_IMAGE:-localhost/python:3.11-slim}

setup_podman
if ! podman image exists "$base"; then
    if [ "$base" = localhost/python:3.11-slim ]; then
        "$here/base-image.sh"
    else
        log "pulling base image $base"; podman pull "$base" >/dev/null
    fi
fi

# The CA bundle the host's pip trusts, and its index settings (a file:// index exists only on the host).
host_pip_config() { python3 -m pip config get "$1" 2>/dev/null || true; }
ca=""
for c in "${PIP_CERT:-}" "$(host_pip_config global.cert)" "${REQUESTS_CA_BUNDLE:-}" "${SSL_CERT_FILE:-}" \
         /etc/ssl/certs/ca-certificates.crt; do
    if [ -n "$c" ] && [ -f "$c" ]; then ca=$c; break; fi
done
index=${PIP_INDEX_URL:-$(host_pip_config global.index-url)}
case "$index" in file:*) index="" ;; esac
extra=""
for u in ${PIP_EXTRA_INDEX_URL:-$(host_pip_config global.extra-index-url)}; do
    case "$u" in file:*) ;; *) extra="${extra:+$extra }$u" ;; esac
done

args=(--format docker --network host --pull=never
      --build-arg "PYTHON_IMAGE=$base"
      -f "$here/Dockerfile" --ignorefile "$here/Dockerfile.dockerignore" -t "$image")
if [ -n "$ca" ]; then
    args+=(-v "$(readlink -f "$ca"):/run/pip-ca.crt:ro" --build-arg PIP_CERT=/run/pip-ca.crt)
fi
[ -n "$index" ] && args+=(--build-arg "PIP_INDEX_URL=$index")
[ -n "$extra" ] && args+=(--build-arg "PIP_EXTRA_INDEX_URL=$extra")

log "building $image from $context (base $base${ca:+, pip CA $ca}${index:+, index $index})"
start=$(date +%s)
buildlog=$(mktemp /var/tmp/pfnn-build.XXXXXX.log)
if ! timeout "${PFNN_BUILD_TIMEOUT:-1500}" podman build "${args[@]}" "$context" > "$buildlog" 2>&1; then
    tail -40 "$buildlog" >&2
    die "podman build failed (full log: $buildlog)"
fi
rm -f "$buildlog"
size=$(podman image inspect --format '{{.Size}}' "$image" | awk '{printf "%.0f MB", $1/1e6}')
log "built $image in $(( $(date +%s) - start ))s, $size"
