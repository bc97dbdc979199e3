"""The numpy retarget (`client.retarget_batch.solve`, what Blender keys with) equals the pure-Python
reference (`Retarget.solve`, what Maya runs) on real results, for the network's own rig and three artist
rigs (T- and A-poses, twist bones, other scales), with and without the foot IK."""

from __future__ import annotations

import numpy as np
import pytest
from benchmarks.bench_retarget import rigs

from pfnn_locomotion.client import retarget, retarget_batch
from pfnn_locomotion.client.request_build import GaitMark, build_animate_request
from pfnn_locomotion.client.skeleton import SkeletonDef
from pfnn_locomotion.proto import locomotion_pb2 as pb

RIGS = dict(rigs())


@pytest.fixture(scope="module")
def results(engine):
    """One real result per rig scale: a turning walk into a jog."""
    out = {}
    sk = SkeletonDef.bundled()
    for name, rest in RIGS.items():
        solver = retarget.Retarget(sk, rest, retarget.detect_preset(sk.names, rest.names).joint_map)
        path = [0, 0, 0, 200, 150, 350, 300, 350]
        request = build_animate_request(pb, path, (GaitMark("walk"), GaitMark("jog", 50.0)), scale=solver.scale)
        out[name] = (solver, engine.animate(request).characters[0])
    return out


@pytest.mark.parametrize("foot_ik", [True, False])
@pytest.mark.parametrize("rig", list(RIGS))
def test_batch_solve_equals_reference(results, rig, foot_ik):
    solver, result = results[rig]
    ref = solver.solve(result, foot_ik=foot_ik)
    got = retarget_batch.solve(solver, result, foot_ik=foot_ik)
    assert got.bones == ref.bones and got.names == ref.names
    assert got.frame_count == ref.frame_count == result.frame_count
    np.testing.assert_allclose(got.local_rotations, np.array(ref.local_rotations), atol=1e-9)
    np.testing.assert_allclose(got.hips_head_cm, np.array(ref.hips_head_cm), atol=1e-7)
    np.testing.assert_allclose(got.heads_cm, np.array(ref.heads_cm), atol=1e-7)


def test_batch_solve_rejects_an_incomplete_result(results):
    solver, result = results["pfnn"]
    short = pb.CharacterResult()
    short.CopyFrom(result)
    del short.joint_rotations[-4:]
    with pytest.raises(ValueError, match="expected"):
        retarget_batch.solve(solver, short)


def test_continuous_flips_like_the_reference():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    series = [tuple(r) for r in q]
    from pfnn_locomotion.client.rotations import make_continuous

    make_continuous(series)
    np.testing.assert_array_equal(retarget_batch.continuous(q), np.array(series))
