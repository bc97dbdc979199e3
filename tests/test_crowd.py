"""Avoidance (engine/avoid.py) and crowd sharding (client/crowd.py) without servers: the options are checked,
characters that never meet are untouched, the quality scenes' plans keep everyone apart, real runs of the
head-on corridor keep the roots apart, and shards never split characters that can meet."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks" / "scenes"))

import crowd_scenes
from pfnn_locomotion.client.crowd import plan_shards
from pfnn_locomotion.codec.request import decode_avoidance, validate_request
from pfnn_locomotion.engine import avoid
from pfnn_locomotion.engine.errors import RequestError
from pfnn_locomotion.engine.geometry.terrain import FlatTerrain
from pfnn_locomotion.engine.prepare import prepare_character
from pfnn_locomotion.engine.specs import Limits
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import character, result_arrays


def prepared(request):
    specs = validate_request(request, Limits(max_characters=2000))
    return [prepare_character(s, FlatTerrain(0.0), Limits(), np.zeros((31, 3))) for s in specs], decode_avoidance(
        request
    )


def planned_min_separation(ps, av) -> float:
    tracks = [avoid.track_of(p, av) for p in ps]
    n = max(len(t.xz) for t in tracks)
    xz = np.stack([t.at(n) for t in tracks])
    return min(float(np.linalg.norm(xz[i + 1 :] - xz[i], axis=-1).min()) for i in range(len(ps) - 1))


def test_avoidance_options_are_checked():
    req = pb.AnimateRequest(characters=[character([[0, 0], [0, 100]]), character([[200, 0], [200, 100]], id="b")])
    assert decode_avoidance(req).enabled
    assert not decode_avoidance(pb.AnimateRequest(characters=[character([[0, 0], [0, 100]])])).enabled
    req.avoidance.enabled = False
    assert not decode_avoidance(req).enabled
    for field, value in (("radius_cm", -1.0), ("avoid_corridor_cm", float("nan")), ("max_yield_seconds", 61.0)):
        bad = pb.AnimateRequest()
        bad.CopyFrom(req)
        setattr(bad.avoidance, field, value)
        with pytest.raises(RequestError) as err:
            decode_avoidance(bad)
        assert err.value.field == f"avoidance.{field}"
    req.characters[0].avoid_radius_cm = -3
    with pytest.raises(RequestError) as err:
        validate_request(req)
    assert err.value.field == "characters[0].avoid_radius_cm"


def test_characters_that_never_meet_keep_their_plans():
    req = crowd_scenes.crowd_groups(10, 150.0, group=1)  # one per group: nobody meets anybody
    ps, av = prepared(req)
    out, report = avoid.apply(ps, av)
    assert all(a is b for a, b in zip(out, ps)) and report.yielded == 0 and report.parts == 0


@pytest.mark.parametrize("name", ["crossing_8", "corridor_2"])
def test_planned_tracks_keep_the_radii_apart(name):
    ps, av = prepared(crowd_scenes.CROWD_SCENES[name]())
    before = planned_min_separation(ps, av)
    out, report = avoid.apply(ps, av)
    assert before < 60.0 <= planned_min_separation(out, av)
    assert report.yielded >= 1 and not any(p.warnings for p in out)


def test_priority_decides_who_yields():
    req = crowd_scenes.corridor_2()
    req.characters[0].avoid_priority = -1  # north now yields to south
    ps, av = prepared(req)
    out, _ = avoid.apply(ps, av)
    assert out[1] is ps[1] and out[0] is not ps[0]


def test_head_on_corridor_keeps_real_roots_apart(engine):
    response = engine.animate(crowd_scenes.corridor_2())
    a, b = (result_arrays(r)["root"][:, [0, 2]] for r in response.characters)
    n = min(len(a), len(b))
    assert np.linalg.norm(a[:n] - b[:n], axis=-1).min() >= 60.0
    assert [list(r.warnings) for r in response.characters] == [[], []]
    req = crowd_scenes.corridor_2()
    req.avoidance.enabled = False
    off = engine.animate(req)
    a, b = (result_arrays(r)["root"][:, [0, 2]] for r in off.characters)
    n = min(len(a), len(b))
    assert np.linalg.norm(a[:n] - b[:n], axis=-1).min() < 60.0  # the scene tests something


def test_shards_keep_parts_whole_balanced_and_deterministic():
    req = crowd_scenes.crowd_groups(60, 150.0, group=5)
    shards = plan_shards(req, 4)
    assert sorted(i for s in shards for i in s.indices) == list(range(60))
    for s in shards:  # a group (5 characters that meet) is never split
        groups = {i // 5 for i in s.indices}
        assert sum(1 for i in s.indices if i // 5 in groups) == 5 * len(groups)
        assert list(s.indices) == sorted(s.indices) and s.request.avoidance.enabled
    costs = [s.character_frames for s in shards]
    assert max(costs) <= 1.25 * min(costs)
    again = plan_shards(req, 4)
    assert [s.indices for s in again] == [s.indices for s in shards]
    assert len(plan_shards(req, 2, max_characters=20)) == 3  # 60 characters, at most 20 per shard
    with pytest.raises(RequestError):
        plan_shards(crowd_scenes.crossing_8(), 2, max_characters=4)  # all 8 can meet
