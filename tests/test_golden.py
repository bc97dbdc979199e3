"""Behaviour freeze: the serialized results of the demo and five scenes (all three modes, a mesh terrain,
several characters, scale != 1) keep the sha256 recorded before the one-boundary redesign. A change that
is meant to alter results regenerates `tests/golden/hashes.json` and says why in its commit."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
import make_golden

HASHES = json.loads((Path(__file__).resolve().parent / "golden" / "hashes.json").read_text())


@pytest.mark.parametrize("name", sorted(HASHES))
def test_results_unchanged(engine, name):
    request = make_golden.requests()[name]
    assert make_golden.digest(engine.animate(request)) == HASHES[name]
