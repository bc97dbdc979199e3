"""Shared fixtures: the real weights (never silently skipped in CI) and one engine per test session."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "pfnn"
for p in (ROOT / "service", ROOT):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))
if not os.environ.get("PFNN_WEIGHTS") and SHARED.is_dir():
    os.environ["PFNN_WEIGHTS"] = str(SHARED)


# One module for the server fixtures whichever way a test imports them (one shared server per run).
import tests.server_fixtures as _server_fixtures  # noqa: E402

sys.modules.setdefault("server_fixtures", _server_fixtures)


@pytest.fixture(scope="session")
def weights_dir():
    from pfnn_locomotion.engine import weights

    try:
        return weights.resolve_weights_dir()
    except weights.WeightsError as exc:
        if os.environ.get("CI"):
            pytest.fail(f"the real weights are required in CI: {exc}")
        pytest.skip(str(exc))


@pytest.fixture(scope="session")
def data_root(weights_dir):
    from pfnn_locomotion.engine.weights import data_root_of

    root = data_root_of(weights_dir)
    if root is None:
        pytest.fail(f"no data root (heightmaps, animations) next to {weights_dir}")
    return root


@pytest.fixture(scope="session")
def pfnn_weights(weights_dir):
    from pfnn_locomotion.engine import weights

    return weights.load(weights_dir)


@pytest.fixture(scope="session")
def engine(weights_dir):
    from pfnn_locomotion.codec import Locomotion

    return Locomotion(weights=weights_dir)
