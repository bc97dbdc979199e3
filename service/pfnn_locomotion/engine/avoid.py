"""Avoidance along the artist's paths (issue 18): before the frame loop, characters that would come closer
than the sum of their body radii give way along their own paths.

Per connected part of the interaction graph (`avoid_graph`), characters are planned in priority order
(higher `avoid_priority` first; ties in request order): each keeps the tracks of those planned before it
clear by `radius_i + radius_j + MARGIN_CM` (less where it stands still). At its first conflict it yields:
a wait that keeps the rest of its track clear of every fixed track (a pure time shift, so it stays out of
the others' swept corridors for as long as they overlap) is found at a point before the meeting, then
realised as a slower stretch (small delays) or a stand segment, and the plan is rebuilt by
`plan.build_plan` (`avoid_yield`), so the same acceleration limits, gait transitions and arrival bisection
apply; an arrival frame that can no longer be met is dropped and said in the character's warnings. The
rebuilt track is checked against all fixed tracks again, to a bounded number of rounds. One that cannot
give way to an earlier one is planned before it instead (bounded). When the request allows a corridor, a
head-on meeting gives sideways instead (`avoid_give`), at each such meeting. Characters with no conflict
keep their plans untouched (the same objects: results are byte-identical).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from ..client.contract import INTERNAL_FPS
from . import avoid_give as ag
from . import avoid_nudge as an
from . import avoid_st as st
from . import avoid_yield as ay
from .avoid_fixed import LAG_FRAMES, Fixed, sq
from .avoid_graph import MARGIN_CM, Track, components, interaction_pairs, plan_xz, slack_frames
from .avoid_verify import apart, verify
from .plan import Plan
from .prepare import Prepared
from .specs import AvoidanceSpec

# Conflicts one character resolves at most (each yield moves its first conflict further along its path).
MAX_YIELDS = 16
# A needed delay up to this (frames) is tried as a slower stretch first: braking to a stop and setting off
# again costs about speed / acceleration = 35 frames on its own at walking speed (plan.py's limit).
SLOW_MAX_FRAMES = 40
# Stops are tried this far (network cm) before where the conflict begins, then at the last point before it
# that is clear of the other's whole track (out of its swept corridor), then at the start.
BACKOFFS_CM = (10.0, 40.0, 90.0)
# Frames added to a realised wait when the rebuilt plan still meets someone (braking and setting off are not
# a pure time shift).
RETRY_FRAMES = (0, 12, 30, 55)
HEAD_ON_COS = -0.7  # directions closer to opposite than ~135 degrees meet head-on
# Reorderings per part, x its size: a character that cannot give way to one planned before it is planned
# before that one instead (at most once per pair), and the part is resumed from there.
RESTARTS_PER_CHARACTER = 1
# At most this many per part (each replans the part from the moved one on): plaza_64 planned 19 pairs closer
MAX_REORDERS = 24  # than their radii at 8, 5 at 24, 12 at 40 (which pairs are left is sensitive to the order)
MAX_GIVES = 8  # sideways gives per character (one per character met head-on)
CLOSE_NOTE = "avoidance: cannot give way to {} (they come closer than their radii)"


@dataclasses.dataclass
class Report:
    """What avoidance did to a job: parts, yields, and the seconds it took."""

    seconds: float = 0.0
    parts: int = 0
    planned: int = 0  # characters in the parts that can meet (planning progress counts these)
    yielded: int = 0  # characters whose plan changed
    reorders: int = 0  # characters planned before one of higher or equal rank that blocked them
    verified: int = 0  # plans changed by the final check of each part's pairs (`avoid_verify`)
    delay_frames: dict[int, float] = dataclasses.field(default_factory=dict)  # character -> largest delay
    # What the check of the animated roots (`avoid_animated`) needs: each part in its final planning order
    # (rank), each planned character's neighbours in the interaction graph and radius (world cm).
    orders: list[list[int]] = dataclasses.field(default_factory=list)
    neighbours: dict[int, tuple[int, ...]] = dataclasses.field(default_factory=dict)
    radii: dict[int, float] = dataclasses.field(default_factory=dict)
    # That check's seconds (its replans and checks; the re-run's frames are the frame loop's) and how many
    # characters it re-planned and kept.
    animated_seconds: float = 0.0
    replanned: int = 0


def radius_of(p: Prepared, avoid: AvoidanceSpec) -> float:
    """A character's body radius in world cm."""
    return p.spec.avoid_radius_cm or avoid.radius_cm * p.spec.scale


def track_of(p: Prepared, avoid: AvoidanceSpec, plan: Plan | None = None, path=None) -> Track:
    path = path or p.path
    plan = plan or p.plan
    return Track(plan_xz(path.xz, path.s, plan.distance_cm, p.spec.scale), radius_of(p, avoid), avoid.corridor_cm)


def apply(
    prepared: list[Prepared],
    avoid: AvoidanceSpec | None,
    check: Callable[[], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[list[Prepared], Report]:
    """The prepared characters with yields planned in (unchanged objects where there is nothing to avoid).
    `check()` (`errors.check_cancel`) runs before each character is planned: a dense crowd's planning takes
    seconds, and a cancelled call or a passed deadline stops it there. `progress(planned, total)` is told
    how many characters of the parts that can meet (`total`) are planned: once when the parts are known,
    after each character, and at the end (never less than before: a reordering resumes a part earlier)."""
    t0 = time.perf_counter()
    report = Report()
    if avoid is None or not avoid.enabled or len(prepared) < 2:
        return prepared, report
    tracks = [track_of(p, avoid) for p in prepared]
    pairs = interaction_pairs(tracks, slack_frames(avoid))
    nbrs: dict[int, set[int]] = {}
    for a, b in pairs.tolist():
        nbrs.setdefault(a, set()).add(b)
        nbrs.setdefault(b, set()).add(a)
    out = list(prepared)
    parts = [part for part in components(len(prepared), pairs) if len(part) >= 2]
    total, base = sum(len(part) for part in parts), 0
    report.planned = total
    if progress is not None and total:
        progress(0, total)
    for part in parts:
        report.parts += 1
        step = None if progress is None else (lambda n, b=base: progress(b + n, total))
        for k, (p, _, delay) in _plan_part(part, prepared, tracks, nbrs, avoid, report, check, step).items():
            out[k] = p
            if delay is not None:
                report.yielded += 1
                report.delay_frames[k] = delay
        base += len(part)
        for k in part:
            report.neighbours[k] = tuple(sorted(nbrs.get(k, ())))
            report.radii[k] = tracks[k].radius
    report.seconds = time.perf_counter() - t0
    return out, report


def _plan_part(part, prepared, tracks, nbrs, avoid, report, check=None, step=None) -> dict:
    """Plan one connected part in priority order (ties: request order), each character clear of those before
    it; one that cannot give way to an earlier one is moved before it and the part resumed from there
    (bounded). Returns character -> (Prepared, Track, delay frames or None when unchanged). `step(n)`: the
    most characters of the part planned so far."""
    order = sorted(part, key=lambda i: (-prepared[i].spec.avoid_priority, i))
    done: dict[int, tuple] = {}
    swapped: set[tuple[int, int]] = set()
    memo: dict[int, tuple] = {}  # character -> (the tracks it kept clear of, what it came to): a resumed part
    # replans only those whose fixed tracks changed (the same inputs give the same plan)
    budget = min(RESTARTS_PER_CHARACTER * len(part), MAX_REORDERS)
    pos = reached = 0
    while pos < len(order):
        if step is not None and pos > reached:
            reached = pos
            step(reached)
        if check is not None:
            check()
        k = order[pos]
        before = set(order[:pos])
        others = [(j, done[j][1]) for j in sorted(nbrs.get(k, ())) if j in before]
        if not others:
            done[k] = (prepared[k], tracks[k], None)
            pos += 1
            continue
        later = [tracks[j] for j in sorted(nbrs.get(k, ())) if j not in before]  # their unavoided tracks
        seen = memo.get(k)
        if seen is not None and _same_tracks(seen[0], others):  # (then the same `later` too)
            p, delay, blockers, track = seen[1]
        else:
            p, delay, blockers = _resolve(prepared[k], tracks[k], others, prepared, avoid, later=later)
            track = tracks[k] if delay is None else track_of(p, avoid)
            memo[k] = (others, (p, delay, blockers, track))
        swap = next((j for j in blockers if (k, j) not in swapped and (j, k) not in swapped), None)
        if swap is not None and budget > 0:
            budget -= 1
            report.reorders += 1
            swapped.add((k, swap))
            pj = order.index(swap)
            order = order[:pj] + [k] + [i for i in order[pj:] if i != k]
            pos = pj
            continue
        done[k] = (p, track, delay)
        pos += 1

    def replan(k: int, others: list) -> tuple:
        p, delay, _ = _resolve(prepared[k], tracks[k], others, prepared, avoid, around_still=True)
        return p, (tracks[k] if delay is None else track_of(p, avoid)), delay

    def nudge(k: int, j: int, others: list) -> tuple | None:
        p, _, delay = done[k]
        limit = int(round(avoid.max_yield_seconds * INTERNAL_FPS))
        return an.nudge(
            p,
            done[k][1],
            j,
            others,
            limit,
            delay or 0.0,
            _wait_points,
            prepared[k].path,
            avoid.corridor_cm,
            prepared[k].plan.distance_cm,
        )

    report.verified += verify(order, done, nbrs, replan, check, nudge)
    _drop_parted(done, nbrs, prepared)
    report.orders.append(list(order))
    if step is not None:
        step(len(order))
    return done


def _drop_parted(done: dict, nbrs, prepared: list[Prepared]) -> None:
    """Take back the CLOSE_NOTE warnings of pairs the final check has parted (their final tracks keep their
    radii apart), in place."""
    for k, (p, tr, delay) in list(done.items()):
        if not p.warnings:
            continue
        said = set(p.warnings)
        parted = {
            note
            for j in nbrs.get(k, ())
            if j in done
            and (note := CLOSE_NOTE.format(prepared[j].spec.id)) in said
            and apart(tr, done[j][1]) >= tr.radius + done[j][1].radius
        }
        if parted:
            done[k] = (dataclasses.replace(p, warnings=[w for w in p.warnings if w not in parted]), tr, delay)


def _same_tracks(a: list, b: list) -> bool:
    """Whether two lists of `(j, Track)` hold the same characters on the same tracks."""
    return len(a) == len(b) and all(
        j == k and (s is t or (s.xz.shape == t.xz.shape and np.array_equal(s.xz, t.xz))) for (j, s), (k, t) in zip(a, b)
    )


def crowd_parts(specs, avoid: AvoidanceSpec | None, limits) -> tuple[list[list[int]], list[int]]:
    """The connected parts of the interaction graph of validated character specs (request order; one part
    per character when avoidance is off) and each character's planned frames (its cost): what the crowd
    client and the crowd Job shard by. The plans are the engine's own (`prepare_character`; the terrain only
    places a start pose's height, so flat ground gives the same plans)."""
    from .geometry.terrain import FlatTerrain
    from .prepare import prepare_character

    zero = np.zeros((31, 3))
    prepared = [prepare_character(s, FlatTerrain(0.0), limits, zero) for s in specs]
    frames = [p.plan.frames for p in prepared]
    if avoid is None or not avoid.enabled or len(prepared) < 2:
        return [[i] for i in range(len(prepared))], frames
    pairs = interaction_pairs([track_of(p, avoid) for p in prepared], slack_frames(avoid))
    return components(len(prepared), pairs), frames


def _resolve(
    p: Prepared, track: Track, others, prepared: list[Prepared], avoid: AvoidanceSpec, around_still=False, later=()
):
    """Plan `p` clear of the fixed tracks `others` ((j, Track)): returns the new Prepared (the same object when
    nothing had to change), its largest delay (plan frames) and the characters it could not give way to.
    `around_still`: a meeting with one standing still gives sideways too (with a corridor; the final check's
    replans, `avoid_verify`: one standing for good cannot be waited out). `later`: the unavoided tracks of
    the neighbours planned after it (a wait on their way is tried last, `_give_way`)."""
    r = track.radius
    limit = int(round(avoid.max_yield_seconds * INTERNAL_FPS))
    fixed = Fixed(others, r, len(track.xz) + limit + 60 + LAG_FRAMES)
    fixed.bind(p.path, p.spec.scale)
    segs, directing, path, plan = list(p.segments), p.directing, p.path, p.plan
    xz = track.xz
    given = ag.Given(p.path, p.path)
    drawn_dist = p.plan.distance_cm  # the unavoided plan, along the drawn path
    warnings: list[str] = []
    skip: set[int] = set()
    gave: set[int] = set()  # those given way to sideways (once each)
    changed = False
    for _ in range(MAX_YIELDS):
        c = fixed.first_conflict(xz, skip)
        if c is None:
            break
        t_c, j = c
        other = fixed.tracks[j]
        thr = r + other.radius + MARGIN_CM
        orig_dist = given.from_drawn(drawn_dist)
        theirs = ay.direction(other.xz, t_c)
        head_on = float(ay.direction(xz, t_c) @ theirs) < HEAD_ON_COS
        standing = around_still and not theirs.any()  # one standing still: step around it
        if (head_on or standing) and avoid.corridor_cm > 0 and j not in gave and len(given.gives) < MAX_GIVES:
            gave.add(j)
            state = (segs, directing, plan, xz, given)
            sideways = ag.give_sideways(p, avoid.corridor_cm, fixed, state, t_c, j, thr)
            if sideways is not None:
                segs, plan, xz, given, notes = sideways
                path, changed = given.path, True
                fixed.bind(path, p.spec.scale)
                warnings += ay.arrival_notes(notes, prepared[j].spec.id)
                continue
        best = _give_way(p, fixed, j, t_c, thr, (segs, directing, path, plan, xz), orig_dist, skip, limit, later)
        if best is None:
            skip.add(j)  # cannot give way to this one: keep the plan (the caller may reorder) and say so
            continue
        segs, directing, plan, xz, notes = best
        changed = True
        warnings += ay.arrival_notes(notes, prepared[j].spec.id)
    met = _met(fixed, xz)
    if met:  # one conflict at a time left some: the whole profile against time (`avoid_st`)
        found = st.plan_waits(p, fixed, limit - st.AFTER_FRAMES, p.path, p.segments, p.directing)
        if found is not None and ay.delay_frames(drawn_dist, found[2].distance_cm) <= limit:
            met2 = _met(fixed, found[3])
            if len(met2) < len(met):
                segs, directing, plan, xz, notes = found
                path, given, changed, met, skip = p.path, ag.Given(p.path, p.path), True, met2, set(met2)
                warnings = ay.arrival_notes(notes, "the crowd")
    blockers = [j for j in met if j in skip]
    for j in blockers:
        if fixed.first_conflict(xz, set(fixed.ids) - {j}, margin_cut=MARGIN_CM) is not None:
            warnings.append(CLOSE_NOTE.format(prepared[j].spec.id))
    if not changed:
        return (p if not warnings else dataclasses.replace(p, warnings=p.warnings + warnings)), None, blockers
    done = dataclasses.replace(p, path=path, plan=plan, segments=segs, directing=directing)
    done.warnings = p.warnings + warnings
    return done, ay.delay_frames(given.from_drawn(drawn_dist), plan.distance_cm), blockers


def _met(fixed: Fixed, xz: np.ndarray) -> list[int]:
    """The fixed characters track `xz` still comes within a threshold of."""
    return fixed.met(xz)


def _give_way(p: Prepared, fixed: Fixed, j: int, t_c: int, thr: float, state, orig_dist, skip, limit: int, later=()):
    """A yield that moves the first conflict (with `j`, at frame `t_c`) further along the path: a slower
    stretch for a small delay, else a wait at a point before the meeting, the wait found as a pure time shift
    of the rest of the track that keeps clear of the fixed tracks, then realised, rebuilt and checked.
    A wait on the way of one planned later (within the threshold of its unavoided track, `later`) is tried
    after the others: standing there, it makes that one wait it out in turn (plaza_64: two stood at each
    other's crossing). Returns `(segments, directing, plan, xz, notes)` or None."""
    segs, directing, path, plan, xz = state
    if t_c <= 0:
        return None
    sc = p.spec.scale
    s_c = float(plan.distance_cm[min(t_c, plan.frames - 1)])
    t = min(t_c, plan.frames - 1)
    v = ay.speed_before(plan.distance_cm, t)
    stop_cost = ay.stop_frames(v)  # braking and setting off again
    tries: list[tuple[str, float, float, float]] = []  # (kind, at, frames, length), gentlest first
    t_before = int(np.searchsorted(plan.distance_cm, s_c - BACKOFFS_CM[0]))
    shift = fixed.needed_wait(xz, plan.distance_cm, t_before, limit, stand=False)
    if shift is not None and 0 < shift <= SLOW_MAX_FRAMES and v > 0.5:
        length = shift * v * ay.SLOW_SCALE / (1 - ay.SLOW_SCALE)
        if s_c - length > 20.0:
            tries.append(("slow", s_c - BACKOFFS_CM[0], shift, length))
    for at in _wait_points(path, plan, sc, s_c, fixed.tracks[j], thr):
        t_w = int(np.searchsorted(plan.distance_cm, at)) if at > 0 else 0
        lag = LAG_FRAMES if t_w > 0 else 0  # the network falls behind after a stop inside the path
        w = fixed.needed_wait(xz, plan.distance_cm, t_w, limit, lag=lag)
        if w is None:  # clear of this one at least; the rest come next
            w = fixed.needed_wait(xz, plan.distance_cm, t_w, limit, only=j, lag=lag)
        if w is not None:
            tries.append(("stand", at, max(w - (0.5 * stop_cost if at > 0 else 0.0), 4.0), 0.0))
    r = thr - fixed.tracks[j].radius - MARGIN_CM
    tries.sort(key=lambda tr: tr[0] == "stand" and _in_way(path, sc, tr[1], r, later))
    best, best_at = None, s_c + 1.0
    for kind, at, frames, length in tries:
        for extra in RETRY_FRAMES:
            segs2, dir2 = ay.with_yield(p, path, segs, directing, kind, at, frames + extra, length + extra * 1.8)
            got = ay.replan_within(p, segs2, path, dir2)
            if got is None or ay.delay_frames(orig_dist, got[0].distance_cm) > limit:
                break
            plan2, notes = got
            xz2 = plan_xz(path.xz, path.s, plan2.distance_cm, sc)
            c2 = fixed.first_conflict(xz2, skip)
            at_c2 = np.inf if c2 is None else float(plan2.distance_cm[min(c2[0], plan2.frames - 1)])
            if at_c2 > best_at:
                best, best_at = (segs2, dir2, plan2, xz2, notes), at_c2
            if at_c2 > best_at - 1e-9 and (c2 is None or fixed.first_conflict(xz2, set(fixed.ids) - {j}) is None):
                return best  # this one is cleared: take it (longer waits would not do better)
    return best


def _in_way(path, scale: float, at: float, radius: float, later) -> bool:
    """Whether a wait at eased distance `at` stands within the threshold of one of the tracks `later`."""
    pt = np.array([np.interp(at, path.s, path.xz[:, 0]), np.interp(at, path.s, path.xz[:, 1])]) * scale
    return any(float(sq(tr.xz[::2] - pt).min()) < (radius + tr.radius + MARGIN_CM) ** 2 for tr in later)


def _wait_points(path, plan: Plan, scale: float, s_c: float, other: Track, thr: float) -> list[float]:
    """Eased distances (network cm) to wait at before a conflict that begins at `s_c`: a little before it,
    the last path point before it that is clear of the other's whole track (outside its swept corridor,
    so any wait there is safe from it), and the start."""
    s = path.s
    before = np.flatnonzero((s < s_c - 2.0) & (s > ay.MIN_STOP_CM))
    pts = path.xz[before] * scale
    theirs = other.xz[::2]
    out = [s_c - b for b in BACKOFFS_CM]
    if len(before):
        lo, hi = theirs.min(0) - thr, theirs.max(0) + thr
        inside = np.flatnonzero(((pts >= lo) & (pts <= hi)).all(1))
        clear = np.ones(len(before), bool)
        for chunk in np.array_split(inside, max(1, len(inside) // 256)):
            if len(chunk):
                d2 = sq(pts[chunk, None] - theirs[None]).min(1)
                clear[chunk] = d2 >= thr * thr
        if clear.any():
            out.append(float(s[before[np.flatnonzero(clear)[-1]]]) - 2.0)
    return sorted({round(a, 3) for a in out if a > ay.MIN_STOP_CM}, reverse=True) + [0.0]
