# shellcheck shell=bash
# Sourced by deploy/base-image.sh and deploy/smoke-test.sh: installs podman and friends when missing
# and points podman at a private configuration that works on the project's build machines
# (root, no systemd, cgroup v1 or v2, no pullable registry, package downloads through a proxy).
#
# Tunables (environment):
#   PFNN_PODMAN_ROOT   podman storage root   (default /var/lib/pfnn-locomotion/containers)
#   PFNN_NO_APT=1      never call apt-get (fail instead when a tool is missing)

log() { printf '[%s] %s\n' "$(date +%H:%M:%S)" "$*" >&2; }
die() { log "ERROR: $*"; exit 1; }

need_tools() {
    # need_tools CMD:PKG ...  -> apt-get install the packages whose command is missing
    local missing=() item cmd pkg
    for item in "$@"; do
        cmd=${item%%:*}; pkg=${item#*:}
        command -v "$cmd" >/dev/null 2>&1 || missing+=("$pkg")
    done
    [ ${#missing[@]} -eq 0 ] && return 0
    [ "${PFNN_NO_APT:-0}" = 1 ] && die "missing tools (packages: ${missing[*]}) and PFNN_NO_APT=1"
    [ "$(id -u)" = 0 ] || die "missing tools (packages: ${missing[*]}); run as root or install them"
    log "installing Debian packages: ${missing[*]}"
    if [ -z "${_PFNN_APT_UPDATED:-}" ]; then
        apt-get update -qq >/dev/null || die "apt-get update failed"
        export _PFNN_APT_UPDATED=1
    fi
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null \
        || die "apt-get install ${missing[*]} failed"
}

setup_podman() {
    need_tools podman:podman runc:runc
    PFNN_PODMAN_ROOT=${PFNN_PODMAN_ROOT:-/var/lib/pfnn-locomotion/containers}
    local conf_dir=$PFNN_PODMAN_ROOT/conf
    mkdir -p "$conf_dir" "$PFNN_PODMAN_ROOT/storage" "$PFNN_PODMAN_ROOT/run"
    cat > "$conf_dir/storage.conf" <<CONF
[storage]
driver = "overlay"
graphroot = "$PFNN_PODMAN_ROOT/storage"
runroot = "$PFNN_PODMAN_ROOT/run"
CONF
    cat > "$conf_dir/containers.conf" <<'CONF'
[containers]
default_ulimits = ["nofile=20000:20000", "nproc=4096:4096"]
[engine]
runtime = "runc"
cgroup_manager = "cgroupfs"
events_logger = "file"
CONF
    export CONTAINERS_STORAGE_CONF=$conf_dir/storage.conf
    export CONTAINERS_CONF=$conf_dir/containers.conf
}
