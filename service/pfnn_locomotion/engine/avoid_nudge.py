"""The final check's last resort for a pair still planned closer than their radii (issue 18,
engine/avoid_verify.py): instead of planning one of the two again from its unavoided plan (which keeps
failing where each way out meets someone else), its *final* plan is changed once, searched against every
neighbour's final track, in this order:

- **A wait at its start** (a pure time shift: its plan's first stand made longer, so the network does not
  fall behind afterwards): one whose start is near the other's path waits there until the other has gone by.
- **Its own wait moved out of the other's corridor**: a stop avoidance put inside the other's swept corridor
  (it waited there for a third) is moved back to the last point before it that is clear of the other's whole
  track, as long: it then passes where it stood about when it set off from there before.
- **A new wait before the other's corridor**, held until the rest of its track keeps clear of everyone.
- **A sideways give** (with a corridor, when it has none yet): its path moved away from the other over the
  whole stretch where the two come within the threshold (nearly parallel paths, say).

Each is checked against the neighbours with the full planning margin first, then with less (NUDGE_CUTS_CM:
the pair is closer than the radii already, so a plan clear by less is still better), realised through
`plan.build_plan` (`avoid_yield`); the caller keeps it only when the part then has fewer pairs closer than
their radii.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import avoid_give as ag
from . import avoid_yield as ay
from .avoid_fixed import LAG_FRAMES, Fixed, sq
from .avoid_graph import MARGIN_CM, Track, plan_xz
from .facing import ALONG_PATH, Directing

# Margins given up (world cm, off MARGIN_CM where it moves) when nothing keeps the full planning margin.
NUDGE_CUTS_CM = (0.0, 5.0, 10.0)
SHIFT_STEP = 4  # frames between the start waits tried
RETRY_FRAMES = (0, 12, 30)  # frames added to a realised stop inside the path (braking, setting off)
GIVE_PAD_CM = 40.0  # a give's plateau reaches this far (world cm, + the threshold) past the close stretch


@dataclasses.dataclass(frozen=True)
class _Budget:
    """The delay a change may bring a character to (`limit`, plan frames), what it has (`delay`), and its
    unavoided plan's distances when the change is measured against them (None: `delay` + what it adds)."""

    limit: int
    delay: float
    unavoided: np.ndarray | None


def _at_ends(a: Track, b: Track) -> bool:
    """Whether no change along the paths can part the two: they start or end closer than their radii, or each
    one's end lies on the other's path (whoever stands there first is in the other's way for good)."""
    radii = a.radius + b.radius
    if float(sq(a.xz[0] - b.xz[0])) < radii**2 or float(sq(a.xz[-1] - b.xz[-1])) < radii**2:
        return True
    return float(sq(b.xz - a.xz[-1]).min()) < radii**2 and float(sq(a.xz - b.xz[-1]).min()) < radii**2


def _close_frames(a: np.ndarray, b: np.ndarray, thr: float) -> tuple[np.ndarray, np.ndarray]:
    """The frames two tracks (standing at their ends after) are within `thr`, and their distances."""
    n = max(len(a), len(b))
    d = np.linalg.norm(Track(a, 0.0).at(n) - Track(b, 0.0).at(n), axis=-1)
    return np.flatnonzero(d < thr), d


def nudge(
    p, track: Track, j: int, others, limit: int, delay: float, wait_points, drawn=None, corridor=0.0, unavoided=None
):
    """One change to `p`'s final plan (`track` its track) that parts it from `j` and keeps clear of all of
    `others` (`[(i, Track)]`, the neighbours' final tracks), within `limit` frames of delay in all (`delay`:
    what it has already). `wait_points(path, plan, scale, s_c, other, thr)`: the eased distances to try a
    stop at before a conflict beginning at `s_c` (engine/avoid.py); `drawn`: its eased path without gives
    (a give is tried only when it still walks it) and `corridor` the request's `avoid_corridor_cm`;
    `unavoided`: its plan's distances without avoidance (along `drawn`), which the delay is measured against
    while it walks `drawn` (else the delay is `delay` + what the change adds, an upper bound). Returns
    `(Prepared, Track, delay)` or None."""
    left = int(limit - delay)
    if j not in dict(others):
        return None
    r, sc = track.radius, p.spec.scale
    if _at_ends(track, dict(others)[j]):
        return None
    fixed = Fixed(others, r, len(track.xz) + max(left, 0) + 60 + LAG_FRAMES)
    budget = _Budget(limit, delay, unavoided if drawn is not None and p.path is drawn else None)
    fixed.bind(p.path, sc)
    other = fixed.tracks[j]
    thr = r + other.radius + MARGIN_CM
    hit, _ = _close_frames(track.xz, other.xz, thr)
    if not len(hit):
        return None
    xz, dist = track.xz, p.plan.distance_cm
    s_c = float(dist[min(int(hit[0]), len(dist) - 1)])
    for cut in NUDGE_CUTS_CM:
        for w in range(SHIFT_STEP, left + 1, SHIFT_STEP):  # at its start
            if fixed.first_conflict(np.vstack([np.repeat(xz[:1], w, 0), xz]), set(), margin_cut=cut) is None:
                got = _realise(p, track, fixed, _stand(p, 0.0, float(w)), budget, cut)
                if got is not None:
                    return got
                break
        for k, sg in enumerate(p.segments):  # its own waits inside the other's corridor, moved out of it
            if sg.gait != "stand" or sg.index != -1 or sg.start_cm <= ay.MIN_STOP_CM:
                continue
            at_xz = np.array([np.interp(sg.start_cm, p.path.s, p.path.xz[:, i]) for i in (0, 1)]) * sc
            if float(sq(other.xz - at_xz).min()) >= (thr - cut) ** 2:
                continue
            got = _moved(
                p, track, fixed, k, wait_points(p.path, p.plan, sc, sg.start_cm, other, thr - cut), budget, cut
            )
            if got is not None:
                return got
        for at in wait_points(p.path, p.plan, sc, s_c, other, thr - cut):  # a new wait before it
            t_w = int(np.searchsorted(dist, at))
            if at <= ay.MIN_STOP_CM or t_w >= len(dist) - 1:
                continue
            w = fixed.needed_wait(xz, dist, t_w, max(left, 0), lag=LAG_FRAMES)
            if w is None:
                continue
            stand = max(w - 0.5 * ay.stop_frames(ay.speed_before(dist, t_w)), 4.0)
            for extra in RETRY_FRAMES:
                got = _realise(p, track, fixed, _stand(p, at, stand + extra), budget, cut)
                if got is not None:
                    return got
        if corridor > 0 and drawn is not None and p.path is drawn:
            got = _give(p, track, fixed, j, thr - cut, corridor, budget, cut)
            if got is not None:
                return got
    return None


def _moved(p, track: Track, fixed: Fixed, k: int, points, budget: _Budget, cut: float):
    """`p` with its stand `k` taken out and a wait at one of `points` (eased distances before it) held until
    the rest keeps clear of `fixed`: as long as the old one first, then as long as needed."""
    sg = p.segments[k]
    segs, dirs, _, _ = _stand(p, 0.0, 0.0, drop=k, add=False)
    base = ay.replan(p, segs, p.path, dirs)[0]
    xz = plan_xz(p.path.xz, p.path.s, base.distance_cm, p.spec.scale)
    most = budget.limit - budget.delay + sg.stand_frames
    for at in points:
        t_w = int(np.searchsorted(base.distance_cm, at))
        if at <= ay.MIN_STOP_CM or t_w >= base.frames - 1:
            continue
        w = fixed.needed_wait(xz, base.distance_cm, t_w, int(max(most, 0)), lag=LAG_FRAMES)
        cost = 0.5 * ay.stop_frames(ay.speed_before(base.distance_cm, t_w))
        for frames in [sg.stand_frames] + ([] if w is None else [max(w - cost, 4.0) + e for e in RETRY_FRAMES]):
            got = _realise(p, track, fixed, _stand(p, at, frames, drop=k), budget, cut)
            if got is not None:
                return got
    return None


def _stand(p, at: float, frames: float, drop: int | None = None, add: bool = True):
    """`p`'s segments and facings with a stand of `frames` at eased distance `at` (and its segment `drop`, a
    stand, taken out first): `(segments, directing, path, Given or None)`."""
    segs = list(p.segments)
    d = p.directing or Directing(specs=tuple(ALONG_PATH for _ in segs))
    specs = list(d.specs)
    if drop is not None:
        del segs[drop], specs[drop]
    d = dataclasses.replace(d, specs=tuple(specs))
    if add:
        segs, d = ay.with_yield(p, p.path, segs, d, "stand", at, frames, 0.0)
    return segs, d, p.path, None


def _give(p, track: Track, fixed: Fixed, j: int, thr: float, corridor: float, budget: _Budget, cut: float):
    """`p`'s path given sideways away from `j` over the stretch where their tracks come within `thr`."""
    hit, d = _close_frames(track.xz, fixed.tracks[j].xz, thr)
    if not len(hit):
        return None
    dist = p.plan.distance_cm
    t_m = int(hit[np.argmin(d[hit])])
    runs = np.split(hit, np.flatnonzero(np.diff(hit) > 1) + 1)
    run = next(r for r in runs if r[0] <= t_m <= r[-1])  # the close stretch around where they pass closest
    s_a, s_b = (float(dist[min(int(t), len(dist) - 1)]) for t in (run[0], run[-1]))
    theirs = Track(fixed.tracks[j].xz, 0.0).at(max(t_m + 1, len(fixed.tracks[j].xz)))
    v = ay.direction(track.xz, t_m)
    lateral = float((theirs[t_m] - track.xz[min(t_m, len(track.xz) - 1)]) @ np.array([-v[1], v[0]]))
    side = 1.0 if abs(lateral) < ag.SIDE_TIE_CM else -float(np.sign(lateral))
    given = ag.Given(p.path, p.path)
    half = 0.5 * (s_b - s_a) + (thr + GIVE_PAD_CM) / p.spec.scale
    new = ag.with_give(given, corridor, p.spec.scale, 0.5 * (s_a + s_b), side, half)
    segs = [
        dataclasses.replace(
            sg, start_cm=float(ag.remap(given, new, sg.start_cm)), end_cm=float(ag.remap(given, new, sg.end_cm))
        )
        for sg in p.segments
    ]
    return _realise(p, track, fixed, (segs, p.directing, new.path, new), budget, cut)


def _realise(p, track: Track, fixed: Fixed, change, budget: _Budget, cut: float):
    """`p` with `change` (`(segments, directing, path, Given or None)`), rebuilt; `(Prepared, Track, delay)`
    when it keeps clear of `fixed` (less `cut`) within the delay left, else None."""
    segs, dirs, path, given = change
    got = ay.replan_within(p, segs, path, dirs)
    if got is None:
        return None
    plan, notes = got
    base = budget.unavoided
    if base is not None:  # against the plan without avoidance (a moved wait can cost less than before)
        total = ay.delay_frames(base if given is None else given.from_drawn(base), plan.distance_cm)
    else:
        before = p.plan.distance_cm if given is None else given.from_drawn(p.plan.distance_cm)
        total = budget.delay + ay.delay_frames(before, plan.distance_cm)
    if total > budget.limit:
        return None
    xz = plan_xz(path.xz, path.s, plan.distance_cm, p.spec.scale)
    if fixed.first_conflict(xz, set(), margin_cut=cut) is not None:
        return None
    done = dataclasses.replace(p, path=path, plan=plan, segments=segs, directing=dirs)
    done.warnings = p.warnings + ay.arrival_notes(notes, "the crowd")
    return done, Track(xz, track.radius, track.reach), total
