#!/bin/sh
# Container entrypoint (run by tini as PID 1, which forwards SIGTERM). Checks the mounts, optionally
# fetches the weights, then execs the CLI so that the server itself receives the signals.
#   PFNN_FETCH_WEIGHTS=1       when /weights holds no weights, download the public release into /cache first
#   PFNN_WEIGHTS_BASE_URL=URL  fetch from this mirror instead of the pinned upstream commit
set -eu

if [ "${1:-}" = serve ]; then
    if [ ! -f "${PFNN_WEIGHTS:-/weights}/Xmean.bin" ] && [ ! -f "${PFNN_WEIGHTS:-/weights}/network/pfnn/Xmean.bin" ]; then
        if [ "${PFNN_FETCH_WEIGHTS:-0}" = 1 ]; then
            echo "pfnn-entrypoint: no weights in ${PFNN_WEIGHTS:-/weights}; fetching the public release into ${PFNN_CACHE:-/cache}" >&2
            if [ -n "${PFNN_WEIGHTS_BASE_URL:-}" ]; then
                pfnn-locomotion weights fetch --base-url "$PFNN_WEIGHTS_BASE_URL"
            else
                pfnn-locomotion weights fetch
            fi
        else
            echo "pfnn-entrypoint: no weights in ${PFNN_WEIGHTS:-/weights}. Fix: mount a verified copy there" \
                 "(podman run -v /path/to/pfnn:/weights:ro ...), or set PFNN_FETCH_WEIGHTS=1 to download it" >&2
        fi
    fi
    cache=${PFNN_CACHE:-/cache}
    if ! ( mkdir -p "$cache" && [ -w "$cache" ] ); then
        echo "pfnn-entrypoint: the ONNX cache $cache is not writable by uid $(id -u). Fix: mount a writable" \
             "volume there (-v pfnn-cache:/cache, or an emptyDir in Kubernetes)" >&2
        exit 78
    fi
fi
exec pfnn-locomotion "$@"
