#!/usr/bin/env bash
# One entry point for a fresh machine: set up, then run the demo or the tests.
#   ./dev.sh demo        install, link the weights, animate the built-in scene into demo_out/
#   ./dev.sh test        install, link the weights, lint, run the whole test suite (unit, integration, Blender, container)
#   ./dev.sh test-fast   lint, then the pytest suite only (no Blender, no container)
#   ./dev.sh lint        ruff check, ruff format --check, mypy, module sizes (see lint() below)
#   ./dev.sh fix         ruff check --fix and ruff format on the linted paths (or on the paths given)
#   ./dev.sh setup       install only
# Weights: PFNN_WEIGHTS if set, else ../shared/pfnn when present (verified and linked into the user cache),
# else the cache as it is (`pfnn-locomotion weights fetch` downloads the public release).
set -euo pipefail
cd "$(dirname "$0")"
ROOT=$(pwd)
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
VENV=${PFNN_VENV:-$ROOT/.venv}

# Lint targets (rules: [tool.ruff] and [tool.mypy] in pyproject.toml). Every finding fails the lint step.
RUFF_PATHS=(service clients benchmarks tools deploy tests)
MYPY_PATHS=(service clients benchmarks tools deploy)  # tests/ too as far as the code above imports it
SIZE_PATHS=(service clients benchmarks tools deploy tests)  # tools/check_module_sizes.py: at most 400 lines a module

setup() {
  if [ ! -x "$VENV/bin/python" ]; then
    echo "== creating $VENV"
    "$PY" -m venv "$VENV"
  fi
  echo "== installing pfnn-locomotion and its test tools"
  "$VENV/bin/python" -m pip install -q --upgrade pip
  "$VENV/bin/python" -m pip install -q -e ".[dev,export]"
  if [ -z "${PFNN_WEIGHTS:-}" ] && [ -d "$ROOT/../shared/pfnn/network/pfnn" ]; then
    echo "== verifying and linking the weights in ../shared/pfnn"
    "$VENV/bin/pfnn-locomotion" weights link "$ROOT/../shared/pfnn"
  fi
}

tools_ready() {
  [ -x "$VENV/bin/ruff" ] && [ -x "$VENV/bin/mypy" ] || setup
}

# Lint: ruff check, ruff format --check, mypy (python 3.11) and the module sizes; all of them run, then any
# finding fails.
lint() {
  local failed=0
  echo "== lint: ruff check, ruff format --check (${RUFF_PATHS[*]}); mypy, module sizes (${MYPY_PATHS[*]})"
  "$VENV/bin/ruff" check --force-exclude "${RUFF_PATHS[@]}" || failed=1
  "$VENV/bin/ruff" format --check --force-exclude "${RUFF_PATHS[@]}" || failed=1
  "$VENV/bin/mypy" "${MYPY_PATHS[@]}" || failed=1
  "$VENV/bin/python" tools/check_module_sizes.py "${SIZE_PATHS[@]}" || failed=1
  if [ "$failed" = 1 ]; then
    echo "== lint failed (\`./dev.sh fix\` fixes what ruff can)" >&2
    return 1
  fi
}

# Maya type check: the Maya client against published Maya stubs (types-maya + maya-stubs), so every maya.cmds flag
# and API 2.0 name it uses exists (tools/maya_typecheck.py, clients/maya/mypy.ini). Always fatal.
maya_typecheck() {
  "$VENV/bin/python" tools/maya_typecheck.py
}

# Fix: what ruff can fix by itself, then the formatter, on the lint paths (or on the paths given).
# Review the diff: an import that looks unused may be a pytest fixture (keep it with `# noqa: F401`).
fix() {
  local targets=("${RUFF_PATHS[@]}")
  if [ $# -gt 0 ]; then targets=("$@"); fi
  "$VENV/bin/ruff" check --fix --force-exclude "${targets[@]}" || true
  "$VENV/bin/ruff" format --force-exclude "${targets[@]}"
}

case "${1:-}" in
  setup) setup ;;
  demo)
    setup
    "$VENV/bin/pfnn-locomotion" demo --out "${2:-demo_out}"
    echo "open ${2:-demo_out}/demo.gif (moving preview), demo.png, demo.glb (any glTF viewer), demo.usda, demo.bvh, demo.json"
    ;;
  lint)
    tools_ready
    lint
    maya_typecheck
    ;;
  fix)
    tools_ready
    fix "${@:2}"
    ;;
  test-fast)
    setup
    lint
    maya_typecheck
    "$VENV/bin/python" -m pytest tests --ignore=tests/blender "${@:2}"
    ;;
  test)
    setup
    lint
    maya_typecheck
    "$VENV/bin/python" -m pytest tests --ignore=tests/blender
    for extra in clients/blender/run_tests.sh deploy/smoke-test.sh; do
      if [ -f "$extra" ]; then
        echo "== $extra"
        PFNN_SERVER_PYTHON="$VENV/bin/python" bash "$extra"
      fi
    done
    ;;
  *)
    sed -n '2,10p' "$0"
    exit 2
    ;;
esac
