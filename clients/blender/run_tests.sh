#!/usr/bin/env bash
# The Blender client's tests in real Blender: makes the bpy environment (setup_test_env.sh), then runs
# tests/blender with it against a real server started from the main environment's Python.
#   PFNN_SERVER_PYTHON=.venv/bin/python bash clients/blender/run_tests.sh [pytest args]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
VENV="${PFNN_BLENDER_VENV:-$ROOT/.venv-blender}"
export PFNN_SERVER_PYTHON="${PFNN_SERVER_PYTHON:-$ROOT/.venv/bin/python}"
if [ ! -x "$PFNN_SERVER_PYTHON" ]; then
  echo "PFNN_SERVER_PYTHON=$PFNN_SERVER_PYTHON is not an interpreter: set it to the main venv's python" >&2
  exit 2
fi
bash "$ROOT/clients/blender/setup_test_env.sh" "$VENV"
cd "$ROOT"
exec "$VENV/bin/python" -m pytest tests/blender "$@"
