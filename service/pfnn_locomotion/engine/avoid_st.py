"""A yielder's whole speed profile planned against time (issue 18): when giving way one conflict at a time
(engine/avoid.py) leaves a character still meeting someone (each wait it tries meets another first), its
progress along its path is searched over (progress, time) against every fixed track at once.

The grid: progress in steps of the unavoided plan's own frames (so the plan's speeds, gaits and its start are
kept; a step of it is "go", staying is "wait"), time in the same steps. A cell is blocked where the
character, there at that time, would come within the threshold of a fixed track at any time from
`BEFORE_FRAMES` before to `AFTER_FRAMES` after: the realised plan brakes and sets off through the acceleration
limits, and the network falls behind after a stop, so it is there a little later than the grid says. The
earliest arrival that can stand at its end for good is found by a sweep over time, and the path back to the
start prefers to keep going as it was (few, long waits); the waits become stand segments (`avoid_yield`),
rebuilt by `plan.build_plan` and checked against the fixed tracks as every other yield is.
"""

from __future__ import annotations

import numpy as np

from . import avoid_yield as ay
from .avoid_fixed import STAND_MARGIN_CM, sq
from .avoid_graph import MARGIN_CM, plan_xz

STEP = 4  # plan frames per grid step, in progress and in time
BEFORE_FRAMES = 8
AFTER_FRAMES = 40  # braking and setting off (about 17 frames behind at a walk) + the network's lag (16)
CHUNK = 32  # progress steps compared at a time (`blocked`)


def blocked(fixed, xz: np.ndarray, steps: int, cut: float = 0.0) -> np.ndarray:
    """`[U, steps]`: whether the character at grid progress `u` (`xz [U,2]`, world cm) at grid time `t` comes
    within a threshold (less `cut`) of a row of `fixed` (an `avoid_fixed.Fixed`) from BEFORE_FRAMES before to
    AFTER_FRAMES after."""
    out = np.zeros((len(xz), steps), bool)
    lo, hi = xz.min(0), xz.max(0)
    frames = np.minimum(np.arange(steps) * STEP, fixed.h - 1)
    for n in range(len(fixed.row_ids)):
        thr = float(fixed.thr[n]) - cut
        if ((fixed.hi[n] < lo - thr) | (fixed.lo[n] > hi + thr)).any():
            continue
        theirs = fixed.xz[n, frames]  # [steps, 2]
        for k in range(0, len(xz), CHUNK):  # consecutive progress steps: a small box, and their times in it
            mine = xz[k : k + CHUNK]
            cols = np.flatnonzero(((theirs >= mine.min(0) - thr) & (theirs <= mine.max(0) + thr)).all(1))
            if len(cols):
                out[k : k + CHUNK, cols] |= sq(mine[:, None] - theirs[cols][None]) < thr * thr
    before, after = BEFORE_FRAMES // STEP, AFTER_FRAMES // STEP
    c = np.concatenate([np.zeros((len(xz), 1), np.int32), np.cumsum(out, 1, dtype=np.int32)], 1)
    t = np.arange(steps)
    a, b = np.maximum(t - before, 0), np.minimum(t + after + 1, steps)  # it is there a little later
    return (c[:, b] - c[:, a]) > 0


def search(fixed, xz_base: np.ndarray, limit: int) -> list[tuple[int, int]] | None:
    """Waits `[(plan frame of the unavoided plan, frames)]` that take the track `xz_base [T,2]` (the unavoided
    plan, world cm) to its end clear of `fixed` within `limit` frames of delay, or None."""
    u_idx = np.r_[np.arange(0, len(xz_base) - 1, STEP), len(xz_base) - 1]
    n_u = len(u_idx)
    steps = n_u + limit // STEP + 1
    go = ~blocked(fixed, xz_base[u_idx], steps)
    wait = ~blocked(fixed, xz_base[u_idx], steps, MARGIN_CM - STAND_MARGIN_CM)  # a standing root stays put
    end_ok = np.flip(np.cumprod(np.flip(wait[-1]))).astype(bool)  # it can stand at its end from then on
    reach = np.zeros((steps, n_u), bool)
    reach[0, 0] = wait[0, 0]
    for t in range(1, steps):
        prev = reach[t - 1]
        reach[t] = prev & wait[:, t]
        reach[t, 1:] |= prev[:-1] & go[1:, t]
        if reach[t, -1] and end_ok[t]:
            return _waits(reach[: t + 1], go, wait, u_idx)
    return None


def _waits(reach: np.ndarray, go: np.ndarray, wait: np.ndarray, u_idx: np.ndarray) -> list[tuple[int, int]]:
    """Back from the end: the waits of a reachable path, keeping on as it went (go or wait) where it can."""
    t, u, going = len(reach) - 1, reach.shape[1] - 1, True
    held: dict[int, int] = {}
    while t > 0:
        can_go = u > 0 and reach[t - 1, u - 1] and go[u, t]
        can_wait = reach[t - 1, u] and wait[u, t]
        if can_go and (going or not can_wait):
            u, going = u - 1, True
        else:
            held[u] = held.get(u, 0) + 1
            going = False
        t -= 1
    return [(int(u_idx[u]), k * STEP) for u, k in sorted(held.items())]


def plan_waits(p, fixed, limit: int, path, segments, directing):
    """The unavoided plan of `p` with the waits `search` finds: `(segments, directing, plan, xz, notes)` or
    None. `segments` are its own (no yields yet) along `path`."""
    sc = p.spec.scale
    base = ay.replan(p, list(segments), path, directing)[0]
    xz_base = plan_xz(path.xz, path.s, base.distance_cm, sc)
    waits = search(fixed, xz_base, limit)
    if waits is None:
        return None
    segs, dirs = list(segments), directing
    for frame, frames in waits:
        at = float(base.distance_cm[frame])
        if at < ay.MIN_STOP_CM:  # made at the start
            at, cost = 0.0, 0.0
        else:
            # half of braking and setting off again
            cost = 0.5 * ay.stop_frames(ay.speed_before(base.distance_cm, frame))
        segs, dirs = ay.with_yield(p, path, segs, dirs, "stand", at, max(frames - cost, 4.0), 0.0)
    got = ay.replan_within(p, segs, path, dirs)
    if got is None:
        return None
    plan, notes = got
    return segs, dirs, plan, plan_xz(path.xz, path.s, plan.distance_cm, sc), notes
