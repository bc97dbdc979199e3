#!/bin/sh
# Container entrypoint (run by tini as PID 1, which forwards SIGTERM). Checks the mounts, optionally
# fetches the weights, then execs the CLI so that the server itself receives the signals.
#   PFNN_FETCH_WEIGHTS=1   when /weights holds no weights, download the public release into /cache first
set -eu

if [ "${1:-}" = serve ]; then
    if [ ! -f "${PFNN_WEIGHTS:-/weights}/Xmean.bin" ] && [ ! -f "${PFNN_WEIGHTS:-/weights}/network/pfnn/Xmean.bin" ]; then
        if [ "${PFNN_FETCH_WEIGHTS:-0}" = 1 ]; then
            echo "pfnn-entrypoint: no weights in ${PFNN_WEIGHTS:-/weights}; fetching the public release into ${PFNN_CACHE:-/cache}" >&2
            pfnn-locomotion weights fetch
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
