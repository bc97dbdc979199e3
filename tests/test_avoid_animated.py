"""The animated check of avoidance (issue 18, `avoid_animated`): real plans and yields, a synthetic frame loop
that follows each plan exactly except where a test makes it drift. A yielder planned clear of a plan the
network then falls behind of is planned again clear of the animated track and re-run alone; everyone else's
records stay the very objects of the first run."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks" / "scenes"))

import crowd_scenes
from pfnn_locomotion.codec.request import decode_avoidance, validate_request
from pfnn_locomotion.engine import avoid, avoid_animated
from pfnn_locomotion.engine.avoid_graph import plan_xz
from pfnn_locomotion.engine.geometry.terrain import FlatTerrain
from pfnn_locomotion.engine.loop import LoopResult
from pfnn_locomotion.engine.prepare import prepare_character
from pfnn_locomotion.engine.specs import Limits
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import result_arrays

LATE_FRAMES = 45  # the drifting character stands this long at its start before following its plan


def crossing():
    """`a` walks along x, `b` crosses its path and yields to it, `c` walks alone far away (no part)."""
    req = pb.AnimateRequest(
        characters=[
            crowd_scenes._walk([[0, 0], [1200, 0]], id="a"),
            crowd_scenes._walk([[500, -480], [500, 700]], id="b"),
            crowd_scenes._walk([[5000, 0], [5000, 900]], id="c"),
        ]
    )
    limits = Limits()
    drawn = [prepare_character(s, FlatTerrain(0.0), limits, np.zeros((31, 3))) for s in validate_request(req, limits)]
    spec = decode_avoidance(req)
    prepared, report = avoid.apply(drawn, spec)
    return drawn, prepared, report, spec


class Loop:
    """A frame loop whose roots follow each plan exactly; `late` ids start LATE_FRAMES late, `onto` maps an id
    to the one whose animated root it walks 10 cm beside (whatever its plan). Records who it ran."""

    def __init__(self, late=(), onto=None):
        self.late, self.onto, self.calls = set(late), dict(onto or {}), []
        self.roots: dict[str, np.ndarray] = {}

    def __call__(self, prepared) -> LoopResult:
        self.calls.append([p.spec.id for p in prepared])
        raws = []
        for p in prepared:
            xz = plan_xz(p.path.xz, p.path.s, p.plan.distance_cm, 1.0)
            if p.spec.id in self.late:
                xz = np.vstack([np.repeat(xz[:1], LATE_FRAMES, 0), xz])
            if p.spec.id in self.onto:
                xz = self.roots[self.onto[p.spec.id]] + [10.0, 0.0]
            self.roots[p.spec.id] = xz
            T = len(xz)
            raws.append({"root": xz @ np.array([1.0, 1j]), "gait": np.zeros((T, 6)), "yaw": np.zeros(T)})
        return LoopResult(raws, np.zeros(len(prepared), bool), 0.0, 0.0)


def closest(raws, i: int, j: int) -> float:
    a, b = (avoid_animated.animated_xz(raws[k], 1.0) for k in (i, j))
    return avoid_animated._apart(a, b)[0]


def test_the_yielder_is_replanned_clear_of_the_animated_track_and_rerun_alone():
    drawn, prepared, report, spec = crossing()
    assert report.orders == [[0, 1]] and report.neighbours == {0: (1,), 1: (0,)}  # `c` meets nobody
    assert prepared[1] is not drawn[1] and prepared[0] is drawn[0]  # `b` yields as planned
    loop = Loop(late={"a"})
    first = loop(prepared)
    assert closest(first.raws, 0, 1) < 60.0  # `a` drifts behind its plan: planned apart, animated not
    delay = report.delay_frames[1]
    out, done = avoid_animated.refine(prepared, drawn, first, spec, report, loop)
    assert loop.calls == [["a", "b", "c"], ["b"]]  # only the offender ran again, once
    assert done.raws[0] is first.raws[0] and done.raws[2] is first.raws[2]  # everyone else's records untouched
    assert out[0] is prepared[0] and out[2] is prepared[2] and out[1] is not prepared[1]
    assert closest(done.raws, 0, 1) >= 60.0
    assert report.replanned == 1 and report.delay_frames[1] > delay  # it waits longer, and says so
    assert report.animated_seconds > 0.0
    assert not [w for p in out for w in p.warnings if "closer than their radii" in w]


def test_a_replan_that_does_not_part_them_is_not_kept_and_the_pair_is_said():
    drawn, prepared, report, spec = crossing()
    loop = Loop(onto={"b": "a"})  # `b` walks beside `a` whatever its plan
    first = loop(prepared)
    out, done = avoid_animated.refine(prepared, drawn, first, spec, report, loop)
    assert loop.calls == [["a", "b", "c"], ["b"]]  # once (no plan of `a` gets away from one walking beside it)
    assert done.raws[1] is first.raws[1] and out[1].plan is prepared[1].plan  # the first plan is kept
    assert report.replanned == 0
    said = [[w for w in p.warnings if "closer than their radii" in w] for p in out]
    assert len(said[0]) == 1 and "of b" in said[0][0] and len(said[1]) == 1 and "of a" in said[1][0]
    assert not said[2]


def test_nothing_runs_again_where_the_animation_keeps_the_plans_apart():
    drawn, prepared, report, spec = crossing()
    loop = Loop()
    first = loop(prepared)
    out, done = avoid_animated.refine(prepared, drawn, first, spec, report, loop)
    assert loop.calls == [["a", "b", "c"]] and done.raws == first.raws and out == prepared
    assert report.replanned == 0


def test_the_rerun_progress_counts_frames_on():
    seen = []
    loop = Loop()
    drawn, prepared, report, spec = crossing()
    first = loop(prepared)

    def run(network, characters, terrain, progress, cancel):
        progress(avoid_animated.Progress(10, 100, 0, len(characters)))
        return loop(characters)

    rerun = avoid_animated.rerunner(run, None, None, seen.append, None, first)
    frames = max(len(r["yaw"]) for r in first.raws)
    got = rerun([prepared[1]])
    rerun([prepared[1]])
    steps = [(p.frames_done, p.frames_total, p.characters_done, p.characters_total) for p in seen]
    assert steps == [
        (frames + 10, frames + 100, 2, 3),  # every character done but the one re-running
        (frames + len(got.raws[0]["yaw"]) + 10, frames + len(got.raws[0]["yaw"]) + 100, 2, 3),
    ]


def test_on_the_real_network_only_the_replanned_run_again(engine, monkeypatch):
    """A dense group of five (`crowd_groups`' 45th of the crowd test's crowd) whose animated roots come closer
    than planned: the check replans and re-runs one of them; everyone else's bytes are those of a run without
    the check, and the one replanned comes closer than the radii to fewer neighbours."""
    from pfnn_locomotion.codec import response

    crowd = crowd_scenes.crowd_groups(300, 150.0, group=5)
    req = pb.AnimateRequest(characters=crowd.characters[220:225])
    result = engine.animate_result(req)
    on = response.animate_response(result)
    monkeypatch.setattr(avoid_animated, "ROUNDS", 0)
    off = response.animate_response(engine.animate_result(req))
    assert result.avoidance is not None and result.avoidance.replanned >= 1

    def motion(r: pb.CharacterResult) -> bytes:  # the motion (which pairs are left is said in warnings)
        return b"".join(np.ascontiguousarray(v).tobytes() for v in result_arrays(r).values())

    changed = [k for k, (a, b) in enumerate(zip(on.characters, off.characters)) if motion(a) != motion(b)]
    assert 1 <= len(changed) <= result.avoidance.replanned  # the replanned ones only

    def close(resp, k):
        roots = [np.asarray(r.root_position_cm).reshape(-1, 3)[:, [0, 2]] for r in resp.characters]
        return sum(avoid_animated._apart(roots[k], roots[j])[0] < 60.0 for j in range(len(roots)) if j != k)

    assert all(close(on, k) < close(off, k) for k in changed)
    assert [r.quality.yield_delay_seconds for k, r in enumerate(on.characters) if k not in changed] == [
        r.quality.yield_delay_seconds for k, r in enumerate(off.characters) if k not in changed
    ]
