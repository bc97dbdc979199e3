"""Pairs the ordered planning leaves closer than their radii (issue 18, plaza_64's p31/p32, p49/p52 and
p43/p45 in small): the final check's one change to a final plan (`avoid_nudge`) and where waits are placed.
Planning only (real plans, `build_plan`), no network: seconds."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks" / "scenes"))

import crowd_scenes
from pfnn_locomotion.codec.request import decode_avoidance, validate_request
from pfnn_locomotion.engine import avoid, avoid_nudge
from pfnn_locomotion.engine import avoid_yield as ay
from pfnn_locomotion.engine.avoid_fixed import Fixed
from pfnn_locomotion.engine.avoid_graph import MARGIN_CM
from pfnn_locomotion.engine.avoid_verify import apart
from pfnn_locomotion.engine.geometry.terrain import FlatTerrain
from pfnn_locomotion.engine.plan import PlanTooLong, build_plan
from pfnn_locomotion.engine.prepare import prepare_character
from pfnn_locomotion.engine.specs import Limits
from pfnn_locomotion.proto import locomotion_pb2 as pb

RADII_CM = 60.0  # two default body radii


def prepared(paths, corridor_cm: float = 0.0):
    req = pb.AnimateRequest(characters=[crowd_scenes._walk(p, id=f"c{i}") for i, p in enumerate(paths)])
    req.avoidance.avoid_corridor_cm = corridor_cm
    spec = decode_avoidance(req)
    specs = validate_request(req, Limits(max_characters=len(paths)))
    return [prepare_character(s, FlatTerrain(0.0), Limits(), np.zeros((31, 3))) for s in specs], spec


def planned(paths, corridor_cm: float = 0.0):
    chars, spec = prepared(paths, corridor_cm)
    out, report = avoid.apply(chars, spec)
    return out, [avoid.track_of(p, spec) for p in out], report


def closest(tracks) -> float:
    return min(apart(tracks[i], tracks[j]) for i in range(len(tracks)) for j in range(i + 1, len(tracks)))


def stands(p) -> list[tuple[float, int]]:
    return [(sg.start_cm, sg.stand_frames) for sg in p.segments if sg.gait == "stand"]


def test_one_whose_start_is_near_the_others_path_waits_there():
    """p31/p32: straight paths crossing at 87 degrees, 65 cm from `c0`'s start and 57 from `c1`'s. Neither
    can wait with the planning margin (`c1` stands in `c0`'s way at its start, `c0` 1 cm short of the
    standing margin); `c0` waiting at its start while `c1` passes keeps them 65 cm apart."""
    d = np.array([np.cos(np.radians(87)), np.sin(np.radians(87))])
    out, tracks, report = planned([[[-65, 0], [1200, 0]], [list(-57 * d), list(1200 * d)]])
    assert closest(tracks) >= RADII_CM  # was 5.8 cm: both walked through at full speed
    assert report.verified >= 1
    assert stands(out[0]) and stands(out[0])[0][0] == 0.0  # the wait is at its start
    assert not [w for p in out for w in p.warnings]  # the "cannot give way" note of the pair is taken back


def test_a_wait_is_not_placed_on_the_way_of_one_planned_later():
    """p49/p52: `c1` has to wait for `c0` (crossing its path at x = 500); the wait 10 cm before the conflict
    is 22 cm off `c2`'s path (x = 400), so `c2`, planned after it, would have to wait that out in turn. It
    waits where it is out of `c2`'s way (its start), and `c2` only slows."""
    out, tracks, _ = planned([[[500, -500], [500, 1500]], [[0, 0], [1500, 0]], [[400, 550], [400, -1200]]])
    assert closest(tracks) >= RADII_CM + MARGIN_CM - 10
    reach = 30.0 + 30.0 + MARGIN_CM
    assert stands(out[1]) and all(s < 400 - reach or s > 400 + reach for s, _ in stands(out[1]))
    assert not stands(out[2])


def crossing_with_a_stand(at_cm: float, frames: int):
    """`c0` walks along x with a stand of `frames` at `at_cm` (as a yield to someone else would put it) on
    `c1`'s path (x = 500), which `c1` walks through while `c0` stands there."""
    chars, spec = prepared([[[0, 0], [1500, 0]], [[500, -700], [500, 1500]]])
    p = chars[0]
    segs, dirs = ay.with_yield(p, p.path, p.segments, p.directing, "stand", at_cm, frames, 0.0)
    plan, _ = ay.replan(p, segs, p.path, dirs)
    p = type(p)(**{**p.__dict__, "plan": plan, "segments": segs, "directing": dirs})
    return p, chars[1], spec


def test_its_own_wait_inside_the_others_corridor_is_moved_out_of_it():
    """p52: a wait of 200 frames at the other's crossing, walked through about halfway into it. Waiting
    at the start as well would take more than the 300 frames of delay allowed; the same wait moved back out
    of the other's corridor parts them."""
    p, other, spec = crossing_with_a_stand(495.0, 200)
    unavoided = prepared([[[0, 0], [1500, 0]]])[0][0].plan.distance_cm
    mine, theirs = avoid.track_of(p, spec), avoid.track_of(other, spec)
    assert apart(mine, theirs) < RADII_CM  # it stands where the other walks through
    delay = ay.delay_frames(unavoided, p.plan.distance_cm)
    got = avoid_nudge.nudge(p, mine, 1, [(1, theirs)], 300, delay, avoid._wait_points, p.path, 0.0, unavoided)
    assert got is not None
    new, track, total = got
    assert apart(track, theirs) >= RADII_CM + 5.0
    assert [s for s, _ in stands(new)] and all(0 < s < 500 - 75 for s, _ in stands(new))  # out of its corridor
    assert total <= 300


def test_a_close_stretch_of_nearly_parallel_paths_gives_sideways():
    """p43/p45 (one's give took it onto the other's path): paths 35 cm apart at their closest, walked at the
    same time. With a corridor, the give moves the path away from the other over the whole close stretch,
    within the corridor (a wait would do too, at 40 frames and more: the give is tried when none does)."""
    paths = [[[0, 0], [1600, 0]], [[0, 160], [800, 35], [1600, 160]]]
    chars, spec = prepared(paths, corridor_cm=90.0)
    mine, theirs = avoid.track_of(chars[0], spec), avoid.track_of(chars[1], spec)
    assert apart(mine, theirs) < RADII_CM
    fixed = Fixed([(1, theirs)], mine.radius, len(mine.xz) + 200)
    fixed.bind(chars[0].path, 1.0)
    budget = avoid_nudge._Budget(600, 0.0, chars[0].plan.distance_cm)
    got = avoid_nudge._give(chars[0], mine, fixed, 1, RADII_CM + MARGIN_CM, 90.0, budget, 0.0)
    assert got is not None
    new, track, delay = got
    assert apart(track, theirs) >= RADII_CM + MARGIN_CM
    assert new.path is not chars[0].path and 0 < delay < 60  # the longer path
    lateral = new.path.xz[:, 1]  # the drawn path is the line z = 0
    assert lateral.min() >= -90.0 - 1e-6 and lateral.max() <= 1e-6  # away from the other, within the corridor
    assert abs(lateral[0]) < 1e-6 and abs(lateral[-1]) < 1e-6  # its ends stay put


def test_a_pair_that_ends_closer_than_their_radii_is_left_as_it_is():
    """crowd_64's c13/c27: paths ending 30 cm apart; no change along them parts the two (said at the ends)."""
    chars, spec = prepared([[[0, 0], [800, 0]], [[800, -600], [800, 30]]])
    mine, theirs = avoid.track_of(chars[0], spec), avoid.track_of(chars[1], spec)
    assert apart(mine, theirs) < RADII_CM
    assert avoid_nudge._at_ends(mine, theirs)  # so no change is searched for (it would cost the whole budget)
    assert avoid_nudge.nudge(chars[0], mine, 1, [(1, theirs)], 600, 0.0, avoid._wait_points) is None
    chars, spec = prepared([[[0, 0], [800, 0]], [[400, -600], [400, 600]]])  # a crossing is no such pair
    assert not avoid_nudge._at_ends(avoid.track_of(chars[0], spec), avoid.track_of(chars[1], spec))


def test_a_yield_past_any_budget_is_dropped_before_its_plan_is_made():
    """A rebuilt plan may take `avoid_yield.most_frames` frames at most: a longer one (a crawl between stops
    stacked centimetres apart once asked for 4 million frames) is refused before any per-frame array exists,
    and the planner drops that yield; the request's own plan says its limit in the field's words."""
    (p,), _ = prepared([[(0.0, 0.0), (0.0, 300.0)]])
    most = ay.most_frames(p)
    ok = ay.with_yield(p, p.path, p.segments, p.directing, "stand", 100.0, 60.0, 0.0)
    assert ay.replan_within(p, ok[0], p.path, ok[1]) is not None
    long = ay.with_yield(p, p.path, p.segments, p.directing, "stand", 100.0, float(most), 0.0)
    assert ay.replan_within(p, long[0], p.path, long[1]) is None
    settle = int(round(p.spec.settle_seconds * 60))
    with pytest.raises(PlanTooLong, match=r"characters\[0\]\.path_xz_cm: needs about \d+ frames .* limit is 50"):
        build_plan(p.path, p.segments, settle, p.spec.field, max_frames=50)
