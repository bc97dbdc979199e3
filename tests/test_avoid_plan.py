"""Avoidance's planning pieces on synthetic tracks (issue 18): the network's lag after a stop inside a path
(`avoid_fixed.lagged`) and the space-time search of a yielder's whole progress against the fixed tracks
(`avoid_st.search`)."""

from __future__ import annotations

import numpy as np

from pfnn_locomotion.engine import avoid_st
from pfnn_locomotion.engine.avoid_fixed import LAG_FRAMES, LAG_RAMP_FRAMES, Fixed, lagged
from pfnn_locomotion.engine.avoid_graph import Track

SPEED = 1.76  # cm per plan frame, a walk


def walk(start, direction, frames: int, stand_at: int | None = None, stand_frames: int = 0, lead: int = 12):
    """A straight track: `lead` frames standing, then walking (with a stop of `stand_frames` at frame
    `stand_at` of the walk)."""
    steps = np.full(frames, SPEED)
    steps[:lead] = 0.0
    if stand_at is not None:
        steps = np.r_[steps[: lead + stand_at], np.zeros(stand_frames), steps[lead + stand_at :]]
    s = np.cumsum(steps) - steps[0]
    return np.asarray(start, float) + s[:, None] * np.asarray(direction, float)


def test_the_lag_follows_a_stop_inside_the_path_only():
    assert lagged(walk([0, 0], [1, 0], 300)) is None  # a start and an end: no stop inside
    assert lagged(walk([0, 0], [1, 0], 300, lead=200)) is None  # a long wait at the start: none either
    xz = walk([0, 0], [1, 0], 300, stand_at=100, stand_frames=60)
    lg, src = lagged(xz)
    resume = 12 + 100 + 60
    assert len(lg) == len(xz) + LAG_FRAMES
    assert np.allclose(lg[:resume], xz[:resume])  # up to setting off again it is where it is planned
    t = resume + LAG_RAMP_FRAMES + 20
    assert src[t] == t - LAG_FRAMES  # then a full lag behind
    assert np.allclose(lg[t], xz[t - LAG_FRAMES])
    assert np.allclose(lg[-1], xz[-1])  # and it still arrives, that much later


def clear(xz: np.ndarray, other: np.ndarray, apart: float) -> bool:
    n = max(len(xz), len(other))
    a, b = Track(xz, 0.0).at(n), Track(other, 0.0).at(n)
    return bool(np.linalg.norm(a - b, axis=-1).min() >= apart)


def held(xz: np.ndarray, frame: int, frames: int) -> np.ndarray:
    """Track `xz` holding `frames` at its frame `frame`."""
    return np.concatenate([xz[:frame], np.repeat(xz[frame : frame + 1], frames, 0), xz[frame:]])


def test_space_time_search_waits_for_both_crossers():
    """The yielder walks along x; two others cross its path at x = 300 one after the other (the second 1.5 s
    after the first). A wait for the first alone meets the second; the search waits for both."""
    yielder = walk([0, 0], [1, 0], 420)
    first = walk([300, -200], [0, 1], 400, lead=60)  # at the crossing at frame 174, the yielder at 182
    second = walk([300, -200], [0, 1], 400, lead=130)  # 70 frames later: in the way of a wait for the first
    radius = 30.0
    fixed = Fixed([(1, Track(first, radius)), (2, Track(second, radius))], radius, len(yielder) + 700)
    apart = 2 * radius + 15.0
    assert not clear(yielder, first, apart)  # the scene tests something
    waits = avoid_st.search(fixed, yielder, 600)
    assert waits
    assert len(waits) == 1  # one wait (it keeps on as it was where it can)
    assert clear(held(yielder, *waits[0]), first, apart) and clear(held(yielder, *waits[0]), second, apart)
    alone = avoid_st.search(Fixed([(1, Track(first, radius))], radius, len(yielder) + 700), yielder, 600)
    assert alone and alone[0][1] < waits[0][1]  # longer than a wait for the first alone, which...
    assert clear(held(yielder, *alone[0]), first, apart) and not clear(held(yielder, *alone[0]), second, apart)
    assert avoid_st.search(fixed, yielder, 40) is None  # not within 40 frames of delay


def _part(*tracks):
    """A planned part of straight tracks, every one a neighbour of every other."""
    done = {k: (None, Track(xz, 30.0), None) for k, xz in enumerate(tracks)}
    nbrs = {k: set(done) - {k} for k in done}
    return list(done), done, nbrs


def test_the_final_check_replans_one_of_a_pair_closer_than_their_radii():
    """Two crossers planned into each other (as a part whose planning could not part them leaves them): the
    final check replans one of them clear of the other, and leaves a part with no such pair as it is."""
    from pfnn_locomotion.engine.avoid_verify import apart, verify

    a = walk([0, 0], [1, 0], 400)
    b = walk([300, -300], [0, 1], 400)  # both at (300, 0) at the same frame
    order, done, nbrs = _part(a, b)
    calls: list[int] = []

    def replan(k, others):  # hold at the start until clear of the others (a pure time shift)
        calls.append(k)
        xz = done[k][1].xz
        for hold in range(0, 600, 10):
            tr = Track(held(xz, 0, hold), 30.0)
            if all(apart(tr, o) >= 60.0 for _, o in others):
                return None, tr, float(hold)
        return done[k]

    assert apart(done[0][1], done[1][1]) < 60.0
    assert verify(order, done, nbrs, replan) == 1
    assert calls == [0]  # the one planned first is tried first
    assert apart(done[0][1], done[1][1]) >= 60.0 and done[0][2] > 0
    calls.clear()
    assert verify(order, done, nbrs, replan) == 0 and calls == []  # nothing left: nothing replanned


def test_the_final_check_keeps_plans_it_cannot_improve():
    from pfnn_locomotion.engine.avoid_verify import VERIFY_ROUNDS, VERIFY_TRIES, verify

    order, done, nbrs = _part(walk([0, 0], [1, 0], 400), walk([300, -300], [0, 1], 400))
    before = dict(done)
    calls: list[int] = []

    def replan(k, others):  # no way out: the same plan again
        calls.append(k)
        return done[k]

    assert verify(order, done, nbrs, replan) == 0
    assert done == before and 0 < len(calls) <= VERIFY_ROUNDS * VERIFY_TRIES


def _first_numpy(fixed: Fixed, xz: np.ndarray, skip: set[int], margin_cut: float):
    """`Fixed._first` as numpy (every row at every frame, then the first hit): the compiled scan must agree."""
    from pfnn_locomotion.engine import avoid_fixed as af

    live = [n for n, j in enumerate(fixed.row_ids) if j not in skip]
    if not live:
        return None
    n = max(len(xz), fixed.h)
    mine = Track(xz, 0.0).at(n)
    theirs = np.stack([Track(fixed.xz[i], 0.0).at(n) for i in live])
    d2 = af.sq(theirs[:, :n] - mine[None])
    still = np.r_[af.sq(np.diff(mine, axis=0)) < af.STILL_CM2, True]
    s = fixed.still[live]
    rows_still = s[:, :n] if n <= fixed.h else np.concatenate([s, np.ones((len(live), n - fixed.h), bool)], 1)
    both = still[None] & rows_still
    m = af.MARGIN_CM
    cut = np.where(both, m - af.BOTH_STILL_MARGIN_CM, np.where(still, m - af.STAND_MARGIN_CM, 0.0)[None])
    hit = d2 < np.maximum((fixed.thr[live] - margin_cut)[:, None] - cut, 0.0) ** 2
    frames = np.flatnonzero(hit.any(0))
    return None if not len(frames) else (int(frames[0]), fixed.row_ids[live[int(np.argmax(hit[:, frames[0]]))]])


def test_the_compiled_first_conflict_equals_the_numpy_scan():
    rng = np.random.default_rng(3)
    for trial in range(60):
        others = []
        for j in range(int(rng.integers(1, 5))):
            start = rng.uniform(-200, 200, 2)
            heading = rng.normal(size=2)
            xz = walk(
                start,
                heading / np.linalg.norm(heading),
                int(rng.integers(50, 400)),
                stand_at=int(rng.integers(0, 40)),
                stand_frames=int(rng.integers(0, 50)),
            )
            others.append((10 + j, Track(xz, float(rng.uniform(20, 40)))))
        heading = rng.normal(size=2)
        mine = walk(
            rng.uniform(-200, 200, 2),
            heading / np.linalg.norm(heading),
            int(rng.integers(50, 500)),
            stand_at=int(rng.integers(0, 60)),
            stand_frames=int(rng.integers(0, 80)),
        )
        fixed = Fixed(others, 30.0, int(rng.integers(100, 600)))
        for skip in (set(), {10}):
            for cut in (0.0, 15.0):
                assert fixed._first(mine, skip, cut) == _first_numpy(fixed, mine, skip, cut), trial
