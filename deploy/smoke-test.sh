#!/usr/bin/env bash
# End-to-end smoke test of the container image, as CI runs it (as root, podman, no registry to pull from):
#   1. make the local python:3.11-slim base (debootstrap) when missing, build deploy/Dockerfile
#   2. run it like production: read-only root filesystem, uid 10001, no capabilities, TLS + token from a
#      mounted secret directory, the PFNN weights mounted read-only at /weights, the ONNX cache on a volume,
#      listening on 0.0.0.0 inside its own network namespace and published on 127.0.0.1 only
#   3. wait for the image's HEALTHCHECK (grpc.health.v1) to report SERVING
#   4. animate one character through the published port (a client container on the host network);
#      a call without the token must be refused; then one attack of each kind of issue 13 (smoke/hostile_client.py:
#      unauthenticated and oversized 250 MiB bodies, a request over the memory budget, a hostile mesh, a stream
#      nobody reads) against the container's 2 GiB memory limit: each answered in time, the server still serving
#   5. SIGTERM: the server must drain and exit 0 within the grace period
#   6. compose.yaml with podman-compose: up, SERVING, published on 127.0.0.1 only, the real
#      `pfnn-locomotion animate --server` through it, stop with exit 0, down
#   7. remove what it made (containers, volumes, networks, secrets, the image; the base image stays as a cache)
#
# Usage: deploy/smoke-test.sh            (from anywhere; exit 0 = passed)
# Environment:
#   PFNN_WEIGHTS_DIR            weights directory or data root (default: ../shared/pfnn beside the repository,
#                               then /work/shared/pfnn)
#   PFNN_SMOKE_NETWORK          slirp4netns (default: own network namespace, -p 127.0.0.1:PORT:50051) or
#                               host (the server then binds 127.0.0.1:PORT, never 0.0.0.0)
#   PFNN_SMOKE_READY_TIMEOUT    seconds to wait for SERVING (default 420: the first start exports ONNX models)
#   PFNN_SMOKE_KEEP=1           keep the image (and print the container's log) at the end
#   PFNN_SMOKE_IMAGE            image tag to build (default localhost/pfnn-locomotion:smoke-<pid>)
#   PFNN_SMOKE_RUN_ARGS         extra `podman run` options for the server, e.g. "--cpus 1 --memory 1g"
#   PFNN_SMOKE_COMPOSE=0        skip the compose step
#   PFNN_SMOKE_BATCH            characters in the second, throughput-measuring request (default 16; 0: none)
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/.." && pwd)
# shellcheck source=podman-env.sh
. "$here/podman-env.sh"

t0=$(date +%s)
step() { log "---- [$(( $(date +%s) - t0 ))s] $*"; }
image=${PFNN_SMOKE_IMAGE:-localhost/pfnn-locomotion:smoke-$$}
network=${PFNN_SMOKE_NETWORK:-slirp4netns}
ready_timeout=${PFNN_SMOKE_READY_TIMEOUT:-420}
keep=${PFNN_SMOKE_KEEP:-0}
name=pfnn-smoke-$$
volume=pfnn-smoke-cache-$$
project=pfnnsmoke$$
work=""

[ "$(id -u)" = 0 ] || die "run as root (podman here runs rootful)"

step "preflight"
weights=""
for d in "${PFNN_WEIGHTS_DIR:-}" "$repo/../shared/pfnn" /work/shared/pfnn; do
    [ -n "$d" ] || continue
    if [ -f "$d/Xmean.bin" ] || [ -f "$d/network/pfnn/Xmean.bin" ]; then weights=$(cd "$d" && pwd); break; fi
    [ -n "${PFNN_WEIGHTS_DIR:-}" ] && [ "$d" = "$PFNN_WEIGHTS_DIR" ] && die "PFNN_WEIGHTS_DIR=$d holds no Xmean.bin (nor network/pfnn/Xmean.bin)"
done
[ -n "$weights" ] || die "no PFNN weights found: set PFNN_WEIGHTS_DIR to a weights directory or data root"
log "weights: $weights (mounted read-only at /weights)"
tools=(podman:podman runc:runc openssl:openssl python3:python3 debootstrap:debootstrap ss:iproute2)
[ "$network" = slirp4netns ] && tools+=(slirp4netns:slirp4netns)
compose=${PFNN_SMOKE_COMPOSE:-1}
[ "$compose" = 1 ] && tools+=(podman-compose:podman-compose)
need_tools "${tools[@]}"
setup_podman
log "podman $(podman version --format '{{.Client.Version}}'), storage $PFNN_PODMAN_ROOT, network mode $network"

cleanup() {
    local rc=$?
    set +e
    if [ -n "$work" ] && podman container exists "$name" 2>/dev/null; then
        if [ $rc != 0 ] || [ "$keep" = 1 ]; then
            log "server log (last 40 lines):"; podman logs --tail 40 "$name" 2>&1 | sed 's/^/    | /' >&2
        fi
        podman rm -f -t 0 "$name" >/dev/null 2>&1
    fi
    podman rm -f -t 0 "$name-client" "$name-cli" >/dev/null 2>&1
    if [ "$compose" = 1 ] && [ -n "$work" ]; then
        timeout 120 podman-compose -p "$project" -f "$here/compose.yaml" down >/dev/null 2>&1
        podman volume rm -f "${project}_pfnn-cache" >/dev/null 2>&1
        podman network rm -f "${project}_default" >/dev/null 2>&1
    fi
    podman volume rm -f "$volume" >/dev/null 2>&1
    if [ "$keep" != 1 ]; then
        podman rmi "$image" >/dev/null 2>&1    # not -f: never remove another run's containers
        podman image prune -f >/dev/null 2>&1   # the build stage left behind (private storage root)
    fi
    [ -n "$work" ] && rm -rf "$work"
    if [ $rc = 0 ]; then step "smoke test PASSED"; else log "smoke test FAILED (exit $rc) after $(( $(date +%s) - t0 ))s"; fi
    exit $rc
}
trap cleanup EXIT
trap 'exit 130' INT TERM

step "base image + build"
"$here/build-image.sh" "$image"
log "image size: $(podman image inspect --format '{{.Size}}' "$image" | awk '{printf "%.0f MB", $1/1e6}')"

step "secrets: self-signed TLS certificate for localhost + bearer token"
work=$(mktemp -d /var/tmp/pfnn-smoke.XXXXXX)
mkdir -p "$work/secrets" "$work/client"
openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost \
    -addext "subjectAltName=DNS:localhost,IP:127.0.0.1" \
    -keyout "$work/secrets/tls.key" -out "$work/secrets/tls.crt" >/dev/null 2>&1 || die "openssl failed"
openssl rand -hex 24 > "$work/secrets/token"
# uid 10001 in the container reads them, as from a Kubernetes Secret volume (test-only material)
chmod 755 "$work" "$work/secrets" "$work/client"; chmod 644 "$work/secrets/"*
cp "$here/smoke/smoke_client.py" "$here/smoke/hostile_client.py" "$here/smoke/request.json" "$work/secrets/tls.crt" "$work/secrets/token" "$work/client/"
chmod 644 "$work/client/"*

if [ -n "$(find "$weights/" \( -type f ! -perm -o=r \) -o \( -type d ! -perm -o=rx \) | head -1)" ]; then
    # the container's uid 10001 must read them, as a Kubernetes volume with fsGroup would allow
    log "some weight files are not world-readable: using a readable copy"
    cp -r "$weights/." "$work/weights" && chmod -R a+rX "$work/weights"
    weights=$work/weights
fi

port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
run_args=(-d --name "$name" --memory 2g
          --read-only --tmpfs /tmp:rw,size=64m --cap-drop ALL --security-opt no-new-privileges
          -v "$weights:/weights:ro" -v "$volume:/cache" -v "$work/secrets:/run/secrets/pfnn:ro")
# shellcheck disable=SC2206  # e.g. PFNN_SMOKE_RUN_ARGS="--cpus 1 --memory 1g" to measure sizing
run_args+=(${PFNN_SMOKE_RUN_ARGS:-})
secret_args=(--tls-cert /run/secrets/pfnn/tls.crt --tls-key /run/secrets/pfnn/tls.key
             --token-file /run/secrets/pfnn/token --stream-write-timeout-s 5)
if [ "$network" = slirp4netns ]; then
    # its own network namespace: listen on every address there, publish on the host's loopback only
    inner_port=50051
    run_args+=(--network slirp4netns -p "127.0.0.1:$port:$inner_port")
    serve_args=(serve --host 0.0.0.0 --port "$inner_port" "${secret_args[@]}" --health-port 50052)
else
    # the host's own network: bind loopback only, never every address of the machine
    inner_port=$port
    hport=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
    run_args+=(--network host)
    serve_args=(serve --host 127.0.0.1 --port "$port" "${secret_args[@]}" --health-port "$hport")
fi

step "start the server container ($network, 127.0.0.1:$port)"
podman run "${run_args[@]}" "$image" "${serve_args[@]}" > "$work/run.out" 2>&1 \
    || { cat "$work/run.out" >&2; die "podman run failed"; }
ss -ltn 2>/dev/null | grep -q ":$port " && log "listening: $(ss -ltn | awk -v p=":$port" '$4 ~ p {print $4}' | tr '\n' ' ')"

step "wait for SERVING (HEALTHCHECK, up to ${ready_timeout}s)"
ready_start=$(date +%s); last_note=0
while :; do
    state=$(podman inspect --format '{{.State.Status}}' "$name" 2>/dev/null || echo gone)
    [ "$state" = running ] || die "the server container stopped before SERVING (state: $state)"
    if podman healthcheck run "$name" >/dev/null 2>&1; then break; fi
    waited=$(( $(date +%s) - ready_start ))
    [ "$waited" -lt "$ready_timeout" ] || die "not SERVING after ${ready_timeout}s"
    if [ $(( waited - last_note )) -ge 15 ]; then
        last_note=$waited
        log "  still starting after ${waited}s: $(podman logs --tail 1 "$name" 2>&1 | cut -c1-160)"
    fi
    sleep 2
done
log "SERVING after $(( $(date +%s) - ready_start ))s; HEALTHCHECK status: $(podman inspect --format '{{.State.Health.Status}}' "$name" 2>/dev/null || echo '?')"
podman exec "$name" pfnn-healthcheck --verbose >&2 || die "the probe on the health-only port failed"
podman exec "$name" pfnn-healthcheck --verbose --tls --target "127.0.0.1:$inner_port" >&2 \
    || die "the probe over TLS on the serving port failed"
user=$(podman top "$name" user 2>/dev/null | sed -n 2p | tr -d ' ')
log "process user in the container: ${user:-?}"
[ -z "$user" ] || [ "$user" != root ] || die "the server runs as root"

step "animate one character through 127.0.0.1:$port"
if ! timeout 600 podman run --rm --name "$name-client" --network host --read-only --cap-drop ALL --no-healthcheck \
    -v "$work/client:/smoke:ro" --entrypoint python "$image" /smoke/smoke_client.py \
    --target "127.0.0.1:$port" --ca /smoke/tls.crt --token-file /smoke/token --request /smoke/request.json \
    --batch "${PFNN_SMOKE_BATCH:-16}" \
    > "$work/client.out" 2>&1; then
    sed 's/^/    /' "$work/client.out" >&2
    die "the animate call failed"
fi
sed 's/^/    /' "$work/client.out" >&2

step "attacks (issue 13) against the 2 GiB container"
if ! timeout 600 podman run --rm --name "$name-client" --network host --read-only --cap-drop ALL --no-healthcheck \
    -v "$work/client:/smoke:ro" --entrypoint python "$image" /smoke/hostile_client.py \
    --target "127.0.0.1:$port" --ca /smoke/tls.crt --token-file /smoke/token --write-timeout 5 \
    > "$work/hostile.out" 2>&1; then
    sed 's/^/    /' "$work/hostile.out" >&2
    die "an attack was not answered as it should be"
fi
sed 's/^/    /' "$work/hostile.out" >&2
[ "$(podman inspect --format '{{.State.Status}}' "$name")" = running ] || die "the server died under the attacks"
podman inspect --format '{{.State.OOMKilled}}' "$name" | grep -q false || die "the server was OOM-killed"
log "server container memory after the calls: $(podman stats --no-stream --format '{{.MemUsage}}' "$name" 2>/dev/null || echo '?')"

step "SIGTERM: drain and exit"
term_start=$(date +%s)
podman kill --signal TERM "$name" >/dev/null
code=$(timeout 60 podman wait "$name" 2>/dev/null) || die "the server did not exit within 60s of SIGTERM"
log "exited with code $code in $(( $(date +%s) - term_start ))s"
[ "$code" = 0 ] || die "exit code $code after SIGTERM (want 0)"
podman logs --tail 3 "$name" 2>&1 | sed 's/^/    | /' >&2

free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
if [ "$compose" = 1 ]; then
    step "compose: podman-compose up (project $project)"
    cport=$(free_port); mport=$(free_port)
    export PFNN_IMAGE=$image PFNN_PORT=$cport PFNN_METRICS_PORT=$mport PFNN_WEIGHTS_DIR=$weights
    timeout 300 podman-compose -p "$project" -f "$here/compose.yaml" up -d --no-build > "$work/compose.out" 2>&1 \
        || { tail -20 "$work/compose.out" >&2; die "podman-compose up failed"; }
    cname=$(podman ps -q --filter "label=com.docker.compose.project=$project" | head -1)
    [ -n "$cname" ] || { tail -20 "$work/compose.out" >&2; die "podman-compose started no container"; }
    binds=$(ss -ltn | awk -v p=":$cport\$" '$4 ~ p {print $4}' | sort -u | tr '\n' ' ')
    log "published: $binds"
    case "$binds" in 127.0.0.1:$cport\ ) ;; *) die "compose publishes gRPC on '$binds', want 127.0.0.1:$cport only" ;; esac
    ready_start=$(date +%s)
    until podman healthcheck run "$cname" >/dev/null 2>&1; do
        [ "$(podman inspect --format '{{.State.Status}}' "$cname")" = running ] || die "the compose service stopped"
        [ $(( $(date +%s) - ready_start )) -lt "$ready_timeout" ] || die "compose service not SERVING"
        sleep 2
    done
    log "compose service SERVING after $(( $(date +%s) - ready_start ))s"
    if ! timeout 300 podman run --rm --name "$name-cli" --network host --read-only --cap-drop ALL --no-healthcheck \
        -v "$work/client:/smoke:ro" --entrypoint pfnn-locomotion "$image" \
        animate /smoke/request.json --server "127.0.0.1:$cport" > "$work/cli.out" 2>&1; then
        sed 's/^/    /' "$work/cli.out" >&2; die "pfnn-locomotion animate --server through compose failed"
    fi
    tr '\r' '\n' < "$work/cli.out" | grep -v '^animating' | grep -v '^$' | sed 's/^/    /' >&2
    python3 - "$mport" <<'PY' || die "no Prometheus metrics on 127.0.0.1:$mport"
import sys, urllib.request
text = urllib.request.urlopen(f"http://127.0.0.1:{sys.argv[1]}/metrics", timeout=10).read().decode()
assert "pfnn_requests_total" in text, text[:300]
PY
    log "metrics on 127.0.0.1:$mport count the call"
    podman stop -t 45 "$cname" >/dev/null 2>&1
    ccode=$(podman inspect --format '{{.State.ExitCode}}' "$cname")
    [ "$ccode" = 0 ] || die "compose service exit code $ccode after stop (want 0)"
    log "compose service stopped with exit code 0"
    timeout 120 podman-compose -p "$project" -f "$here/compose.yaml" down >/dev/null 2>&1 || true
fi
