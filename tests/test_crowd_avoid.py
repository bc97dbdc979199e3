"""Avoidance on hard meetings, measured on the output roots (issue 18): a near-opposite crossing whose paths
run within the radii for about 4 m (the yielder waits outside the other's swept corridor until it has passed
the whole shared stretch), a crowded start edge (five characters 1.25 m apart whose paths cut across each
other's starts) and a character meeting two others head-on in turn (a sideways give at each). With avoidance
on no two roots come closer than their radii; with it off they do (the scenes test something)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks" / "scenes"))

import crowd_scenes
from pfnn_locomotion.codec import response
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import result_arrays

RADII_CM = 60.0  # two default body radii (30 cm each at scale 1)


def near_opposite() -> pb.AnimateRequest:
    return pb.AnimateRequest(
        characters=[
            crowd_scenes._walk([[0, 0], [0, 1200]], id="a"),
            crowd_scenes._walk([[150, 1000], [-150, 200]], id="b"),  # 20 degrees off head-on
        ]
    )


def plaza_edge() -> pb.AnimateRequest:
    """Five starts 1.25 m apart on one edge (the first draw of `plaza_64`, whose paths could run along their
    side): three leave it at 3-17 degrees, through the others' starts."""
    paths = [
        [[-937.5, -1000.0], [1100.0, -378.1]],
        [[-812.5, -1000.0], [-309.4, 1100.0]],
        [[-687.5, -1000.0], [-1100.0, 653.1]],
        [[-562.5, -1000.0], [1100.0, -653.1]],
        [[-437.5, -1000.0], [1100.0, -928.1]],
    ]
    return pb.AnimateRequest(characters=[crowd_scenes._walk(p, id=f"p{i:02d}") for i, p in enumerate(paths)])


def closest(response: pb.AnimateResponse) -> float:
    """The closest two roots ever get (cm); a character that has finished stands at its end."""
    roots = [result_arrays(r)["root"][:, [0, 2]] for r in response.characters]
    n = max(len(r) for r in roots)
    xz = np.stack([np.vstack([r, np.repeat(r[-1:], n - len(r), 0)]) for r in roots])
    return min(float(np.linalg.norm(xz[i + 1 :] - xz[i], axis=-1).min()) for i in range(len(xz) - 1))


@pytest.mark.parametrize("scene", [near_opposite, plaza_edge])
def test_hard_meetings_keep_the_real_roots_apart(engine, scene):
    result = engine.animate_result(scene())
    on = response.animate_response(result)
    assert closest(on) >= RADII_CM
    assert not [w for r in on.characters for w in r.warnings]  # nothing left unresolved
    assert result.avoidance is not None and result.avoidance.yielded >= 1
    delays = [r.quality.yield_delay_seconds for r in on.characters]  # what avoidance cost each, in its report
    assert all(r.quality.HasField("yield_delay_seconds") for r in on.characters) and max(delays) > 0
    assert delays == pytest.approx(
        [result.avoidance.delay_frames.get(k, 0.0) / 60 for k in range(len(delays))], abs=1e-3
    )
    off_req = scene()
    off_req.avoidance.enabled = False
    off = engine.animate(off_req)
    assert closest(off) < RADII_CM
    assert not any(r.quality.HasField("yield_delay_seconds") for r in off.characters)  # said only when it ran


def two_head_on() -> pb.AnimateRequest:
    """`c` walks 18 m along one line and meets `a` (at about 3 m) and then `b` (at about 8.5 m) head-on, each
    25 cm off its line, for metres on end: no wait parts them (each walks through `c`'s path), only a
    sideways give at each meeting does. `a` and `b` have the higher priority and never meet each other."""
    req = pb.AnimateRequest(
        characters=[
            crowd_scenes._walk([[25, 600], [25, -400]], id="a"),
            crowd_scenes._walk([[-25, 1700], [-25, 600]], id="b"),
            crowd_scenes._walk([[0, 0], [0, 1800]], id="c"),
        ]
    )
    req.characters[0].avoid_priority = req.characters[1].avoid_priority = 1
    req.avoidance.avoid_corridor_cm = crowd_scenes.CORRIDOR_CM
    return req


def test_gives_sideways_at_every_head_on_meeting(engine):
    """The lower-priority `c` gives way to both: it steps aside at each meeting (not only its first), the
    higher-priority `a` and `b` keep their motion exactly, and no two roots come closer than their radii."""
    result = engine.animate_result(two_head_on())
    on = response.animate_response(result)
    assert result.avoided is not None  # the plans it animated: only c's changed, along a path given sideways
    assert result.avoided[:2] == [None, None]
    drawn, animated = result.avoided[2]
    assert animated.path is not drawn.path and animated.plan.frames > 0
    off_req = two_head_on()
    off_req.avoidance.enabled = False
    off = engine.animate(off_req)
    assert closest(off) < RADII_CM
    assert closest(on) >= RADII_CM
    assert not [w for r in on.characters for w in r.warnings]
    for k in (0, 1):  # the higher-priority ones are untouched
        assert on.characters[k].root_position_cm == off.characters[k].root_position_cm
    root = result_arrays(on.characters[2])["root"][:, [0, 2]]
    for z in (300.0, 850.0):  # aside at both meetings (away from the one it meets), back on its line between
        near = np.abs(root[:, 1] - z) < 30
        assert np.abs(root[near, 0]).min() > 45.0
    assert np.abs(root[-1, 0]) < 5.0


def test_a_cancelled_call_stops_avoidance_planning(engine, monkeypatch):
    """A dense crowd plans for seconds before its first frame: a cancelled call (the client gone, the deadline
    passed) stops the planning before the next character, not after the whole crowd."""
    from pfnn_locomotion.engine import avoid
    from pfnn_locomotion.engine.errors import Cancelled

    resolved: list[int] = []
    resolve = avoid._resolve

    def counted(*args, **kwargs):
        resolved.append(1)
        return resolve(*args, **kwargs)

    monkeypatch.setattr(avoid, "_resolve", counted)
    engine.animate_result(plaza_edge())
    planned = len(resolved)
    assert planned >= 3  # the crowd has several yielders to plan
    resolved.clear()
    with pytest.raises(Cancelled):
        engine.animate_result(plaza_edge(), cancel=lambda: len(resolved) >= 1)
    assert len(resolved) == 1
