#!/usr/bin/env bash
# One entry point for a fresh machine: set up, then run the demo or the tests.
#   ./dev.sh demo        install, link the weights, animate the built-in scene into demo_out/
#   ./dev.sh test        install, link the weights, run the whole test suite (unit, integration, Blender, container)
#   ./dev.sh test-fast   the pytest suite only (no Blender, no container)
#   ./dev.sh setup       install only
# Weights: PFNN_WEIGHTS if set, else ../shared/pfnn when present (verified and linked into the user cache),
# else the cache as it is (`pfnn-locomotion weights fetch` downloads the public release).
set -euo pipefail
cd "$(dirname "$0")"
ROOT=$(pwd)
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
VENV="$ROOT/.venv"

setup() {
  if [ ! -x "$VENV/bin/python" ]; then
    echo "== creating $VENV"
    "$PY" -m venv "$VENV"
  fi
  echo "== installing pfnn-locomotion and its test tools"
  "$VENV/bin/python" -m pip install -q --upgrade pip
  "$VENV/bin/python" -m pip install -q -e ".[dev]"
  if [ -z "${PFNN_WEIGHTS:-}" ] && [ -d "$ROOT/../shared/pfnn/network/pfnn" ]; then
    echo "== verifying and linking the weights in ../shared/pfnn"
    "$VENV/bin/pfnn-locomotion" weights link "$ROOT/../shared/pfnn"
  fi
}

case "${1:-}" in
  setup) setup ;;
  demo)
    setup
    "$VENV/bin/pfnn-locomotion" demo --out "${2:-demo_out}"
    echo "open demo_out/demo.png (preview), demo_out/demo.bvh (any DCC's BVH importer), demo_out/demo.json"
    ;;
  test-fast)
    setup
    "$VENV/bin/python" -m pytest tests --ignore=tests/blender "${@:2}"
    ;;
  test)
    setup
    "$VENV/bin/python" -m pytest tests --ignore=tests/blender
    for extra in clients/blender/run_tests.sh deploy/smoke-test.sh; do
      if [ -f "$extra" ]; then
        echo "== $extra"
        PFNN_SERVER_PYTHON="$VENV/bin/python" bash "$extra"
      fi
    done
    ;;
  *)
    sed -n '2,9p' "$0"
    exit 2
    ;;
esac
