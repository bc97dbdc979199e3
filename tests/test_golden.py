"""Behaviour freeze: the demo and five scenes (all three modes, a mesh terrain, several characters,
scale != 1). On a platform with recorded hashes (`make_golden.platform()`), the serialized results keep their
sha256 exactly; on every platform the motion stays within a few millimetres of `reference.npz`. A change
that is meant to alter results re-records both with `tests/golden/make_golden.py` and says why in its
commit (see that file)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
import make_golden

HASHES = make_golden.load_hashes()
REFERENCE = dict(np.load(Path(__file__).resolve().parent / "golden" / "reference.npz"))
SCENES = sorted(make_golden.requests())
# Wider than int8 against fp32 on these scenes (root at most 0.72 cm, joints 0.78 cm on average), far
# narrower than a behaviour change (a frame count, a path, a gait).
ROOT_MAX_CM = 2.5
JOINT_MEAN_CM = 1.5


@pytest.fixture(scope="module")
def results(engine):
    return {name: engine.animate(request) for name, request in make_golden.requests().items()}


@pytest.mark.parametrize("name", SCENES)
def test_results_unchanged(results, name):
    platform = make_golden.platform()
    if platform not in HASHES:
        pytest.skip(f"no hashes recorded for {platform} (recorded: {sorted(HASHES)}); the reference test checks it")
    assert make_golden.digest(results[name]) == HASHES[platform][name]


@pytest.mark.parametrize("name", SCENES)
def test_results_close_to_reference(results, name):
    got = make_golden.reference_arrays({name: results[name]})
    assert sorted(got) == sorted(k for k in REFERENCE if k.startswith(f"{name}/")), "the characters changed"
    for key, value in got.items():
        want = REFERENCE[key]
        assert value.shape == want.shape, f"{key}: frames {value.shape[0]} != recorded {want.shape[0]}"
        dist_cm = np.linalg.norm((value - want) / 10.0, axis=-1)
        if key.endswith("/root"):
            assert dist_cm.max() <= ROOT_MAX_CM, f"{key}: root off the recorded motion by {dist_cm.max():.2f} cm"
        else:
            assert dist_cm.mean() <= JOINT_MEAN_CM, f"{key}: joints off by {dist_cm.mean():.2f} cm on average"
