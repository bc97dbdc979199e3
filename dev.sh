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

# ---- lint configuration (rules: [tool.ruff] and [tool.mypy] in pyproject.toml)
# service/ and clients/ are being restructured on other branches, with the tests and benchmarks that belong to
# them (SERVICE_OWNED). While LINT_STRICT_SERVICE=0 their findings are summarised but do not fail the lint step;
# set it to 1 once the restructure has landed (then `./dev.sh fix`, and fix what remains by hand).
LINT_STRICT_SERVICE=${LINT_STRICT_SERVICE:-0}
LINT_PATHS=(benchmarks tools deploy tests)  # always clean: ruff; mypy on all but tests/
SERVICE_PATHS=(service clients)
SERVICE_OWNED=(benchmarks/bench_blender.py benchmarks/bench_retarget.py tests/blender tests/maya_fake
  tests/rig_layouts.py "tests/test_maya_*.py" "tests/test_terrain*.py")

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

tools_ready() {
  [ -x "$VENV/bin/ruff" ] && [ -x "$VENV/bin/mypy" ] || setup
}

# Lint: ruff check, ruff format --check and mypy (python 3.11), then tools/check_module_sizes.py (at most 400 lines
# a module). LINT_PATHS must be clean; SERVICE_PATHS and SERVICE_OWNED too once LINT_STRICT_SERVICE=1.
lint() {
  local ruff="$VENV/bin/ruff" mypy="$VENV/bin/mypy" py="$VENV/bin/python" owned owned_re
  owned=$(IFS=,; echo "${SERVICE_OWNED[*]}")
  owned_re="^($(printf '%s|' "${SERVICE_OWNED[@]}" | sed 's/\./\\./g; s/\*/.*/g; s/|$//'))"
  echo "== lint: ${LINT_PATHS[*]} (without ${SERVICE_OWNED[*]})"
  local failed=0
  "$ruff" check --force-exclude --extend-exclude "$owned" "${LINT_PATHS[@]}" || failed=1
  "$ruff" format --check --force-exclude --extend-exclude "$owned" "${LINT_PATHS[@]}" || failed=1
  "$mypy" --follow-imports=silent --exclude "$owned_re" benchmarks tools deploy || failed=1
  "$py" tools/check_module_sizes.py benchmarks tools || failed=1

  local targets=("${SERVICE_PATHS[@]}") pattern file
  for pattern in "${SERVICE_OWNED[@]}"; do
    for file in $pattern; do [ -e "$file" ] && targets+=("$file"); done
  done
  if [ "$LINT_STRICT_SERVICE" = 1 ]; then
    echo "== lint: ${targets[*]}"
    "$ruff" check --force-exclude "${targets[@]}" || failed=1
    "$ruff" format --check --force-exclude "${targets[@]}" || failed=1
    "$mypy" "${SERVICE_PATHS[@]}" benchmarks/bench_blender.py benchmarks/bench_retarget.py || failed=1
    "$py" tools/check_module_sizes.py "${SERVICE_PATHS[@]}" || failed=1
  else
    echo "== lint: ${targets[*]}: a summary, not fatal while LINT_STRICT_SERVICE=0" \
      "(details: LINT_STRICT_SERVICE=1 ./dev.sh lint)"
    "$ruff" check --force-exclude --statistics "${targets[@]}" || true
    "$ruff" format --check --force-exclude "${targets[@]}" 2>&1 | tail -n 1 || true
    "$mypy" "${SERVICE_PATHS[@]}" benchmarks/bench_blender.py benchmarks/bench_retarget.py 2>&1 | tail -n 1 || true
    "$py" tools/check_module_sizes.py "${SERVICE_PATHS[@]}" || true
  fi
  if [ "$failed" = 1 ]; then
    echo "== lint failed (\`./dev.sh fix\` fixes what ruff can)" >&2
    return 1
  fi
}

# Fix: what ruff can fix by itself, then the formatter. Review the diff: an unused import may be a pytest fixture.
fix() {
  local targets=("$@")
  if [ ${#targets[@]} -eq 0 ]; then
    targets=("${LINT_PATHS[@]}")
    if [ "$LINT_STRICT_SERVICE" = 1 ]; then targets+=("${SERVICE_PATHS[@]}"); fi
  fi
  local exclude=()
  if [ "$LINT_STRICT_SERVICE" != 1 ] && [ $# -eq 0 ]; then
    exclude=(--extend-exclude "$(IFS=,; echo "${SERVICE_OWNED[*]}")")
  fi
  "$VENV/bin/ruff" check --fix --force-exclude "${exclude[@]}" "${targets[@]}" || true
  "$VENV/bin/ruff" format --force-exclude "${exclude[@]}" "${targets[@]}"
}

case "${1:-}" in
  setup) setup ;;
  demo)
    setup
    "$VENV/bin/pfnn-locomotion" demo --out "${2:-demo_out}"
    echo "open demo_out/demo.gif (moving preview), demo.png, demo.glb (any glTF viewer), demo.usda, demo.bvh, demo.json"
    ;;
  lint)
    tools_ready
    lint
    ;;
  fix)
    tools_ready
    fix "${@:2}"
    ;;
  test-fast)
    setup
    lint
    "$VENV/bin/python" -m pytest tests --ignore=tests/blender "${@:2}"
    ;;
  test)
    setup
    lint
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
