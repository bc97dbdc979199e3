#!/usr/bin/env bash
# Creates (idempotently) the Python 3.11 environment in which the Blender tests and benchmark run:
# `bpy` from PyPI (which pins numpy<2, hence its own venv), grpcio, protobuf, googleapis-common-protos
# (google.rpc: the rich error details) and pytest. The project's
# light client modules are put on the path with a .pth file pointing at service/ (no engine deps).
#   usage: bash clients/blender/setup_test_env.sh [VENV_DIR]   (default: .venv-blender in the repo root)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
VENV="${1:-$ROOT/.venv-blender}"
PY="${PYTHON311:-python3.11}"

if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
want_bpy="5.0.1"
if ! "$VENV/bin/python" -c "import importlib.metadata as m, sys; sys.exit(m.version('bpy') != '$want_bpy')" 2>/dev/null \
   || ! "$VENV/bin/python" -c "import grpc, google.protobuf, google.rpc.error_details_pb2, pytest" 2>/dev/null; then
  "$VENV/bin/pip" install --quiet --disable-pip-version-check \
    "bpy==$want_bpy" "grpcio>=1.66" "grpcio-health-checking>=1.66" "protobuf>=7.35" "googleapis-common-protos>=1.63" "pytest>=8"
fi
SITE="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
echo "$ROOT/service" > "$SITE/pfnn_locomotion_service.pth"
"$VENV/bin/python" -c "import bpy, grpc, google.protobuf as pb; print('blender test env:', bpy.app.version_string, 'protobuf', pb.__version__)"
