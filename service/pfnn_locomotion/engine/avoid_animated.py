"""Animate, check, re-plan (issue 18): avoidance plans against a model of how the network follows a plan
(`avoid_fixed.lagged`), but after stops and starts the network falls behind, or runs ahead of, its planned
speed by more than the model says, and two characters planned apart come closer than their radii.

After the first frame loop, each part avoidance planned (`avoid.Report.orders`) is checked on the animated
roots (network roots as `finish` holds them, at world size, one per plan frame; a finished character stands
at its end). Of each pair closer than the sum of their radii the lower-ranked one (it yielded) is planned
again from its drawn plan (`avoid._resolve`) clear of all its neighbours' *animated* tracks, each widened by
the margin its own animation missed its plan by near the meeting, and the re-planned characters run again
through the same runner (rows are independent: everyone else's bytes stay the same). A new plan is kept only
if its character comes closer than the radii to fewer neighbours than before (their animated roots, in rank
order, so a part's count only falls); at most ROUNDS rounds. Everything depends on the part alone, so sharded
crowds give the bytes one server does. A pair still closer than its radii is said in both characters'
warnings.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from ..client.contract import INTERNAL_FPS
from . import avoid
from . import avoid_yield as ay
from .avoid_fixed import lagged
from .avoid_graph import MARGIN_CM, Track
from .avoid_verify import apart
from .finish import hold_standing_root
from .loop import LoopResult
from .prepare import Prepared
from .specs import AvoidanceSpec, Progress

ROUNDS = 2  # check-replan-rerun rounds at most
MAX_REPLANS = 8  # characters re-planned per part and round at most (each is one character's planning)
GAP_WINDOW_FRAMES = 60  # the plan-vs-animation gap is measured this many frames either side of the closest
GAP_MARGIN_MAX_CM = 40.0  # the margin learned from that gap, at most (world cm, beyond MARGIN_CM)
# A further yield is added to a current plan with at most this many stops inside its path: stops stacked a few
# cm apart make `build_plan` crawl between them (bench_crowd's crowd: a 4-million-frame plan from a plan with 3
# such stops; `avoid_yield.most_frames` now stops such a plan before it is made, and the yield is dropped).
MAX_INNER_STANDS = 1


def rerunner(run, network, loop_terrain, progress, cancel, first: LoopResult) -> Callable[[list], LoopResult]:
    """`rerun(characters)`: those through `run` (the job's runner) once more. Its progress counts frames on
    from those already shown (each re-run's total added to the total), so the frame counter never goes back;
    every character counts as done but those re-running."""
    shown = [max((len(r["yaw"]) for r in first.raws), default=0)]
    n = len(first.raws)

    def rerun(characters: list[Prepared]) -> LoopResult:
        after = None
        if progress is not None:
            at = shown[0]

            def after(p: Progress) -> None:
                progress(
                    dataclasses.replace(
                        p,
                        frames_done=at + p.frames_done,
                        frames_total=at + p.frames_total,
                        characters_done=n - p.characters_total + p.characters_done,
                        characters_total=n,
                    )
                )

        got = run(network, characters, loop_terrain, after, cancel)
        shown[0] += max((len(r["yaw"]) for r in got.raws), default=0)
        return got

    return rerun


def animated_xz(raw: dict, scale: float) -> np.ndarray:
    """`[T,2]` world cm: a character's animated root per frame, held where it stands as `finish` holds it."""
    root = raw["root"]
    held = root + hold_standing_root(root, raw["gait"][:, 0], np.array([len(root)]))
    return np.stack([held.real, held.imag], -1) * scale


def _apart(a: np.ndarray, b: np.ndarray) -> tuple[float, int]:
    """The closest two tracks come (each standing at its end after it) and the frame."""
    n = max(len(a), len(b))
    d = np.linalg.norm(Track(a, 0.0).at(n) - Track(b, 0.0).at(n), axis=-1)
    t = int(np.argmin(d))
    return float(d[t]), t


def close_to(k: int, xz: np.ndarray, tracks: dict, report: avoid.Report) -> dict[int, tuple[float, int]]:
    """Neighbours of `k` whose animated roots come closer to `xz` than the sum of radii: j -> (cm, frame)."""
    out = {}
    for j in report.neighbours.get(k, ()):
        d, t = _apart(xz, tracks[j])
        if d < report.radii[k] + report.radii[j]:
            out[j] = (d, t)
    return out


def gap_margin(p: Prepared, xz: np.ndarray, avoid_spec: AvoidanceSpec, frames: list[int]) -> float:
    """World cm by which `p`'s animated root `xz` strayed from its plan as followed (lagged after its stops)
    within GAP_WINDOW_FRAMES of `frames`, beyond the planning margin (0 .. GAP_MARGIN_MAX_CM)."""
    plan = avoid.track_of(p, avoid_spec).xz
    lg = lagged(plan)
    followed = plan if lg is None else lg[0]
    n = max(len(followed), len(xz))
    gap = np.linalg.norm(Track(followed, 0.0).at(n) - Track(xz, 0.0).at(n), axis=-1)
    near = np.zeros(n, bool)
    for t in frames:
        near[max(t - GAP_WINDOW_FRAMES, 0) : t + GAP_WINDOW_FRAMES + 1] = True
    return float(np.clip(gap[near].max() - MARGIN_CM, 0.0, GAP_MARGIN_MAX_CM)) if near.any() else 0.0


def _same_plan(a: Prepared, b: Prepared) -> bool:
    return a.path is b.path and np.array_equal(a.plan.distance_cm, b.plan.distance_cm)


def refine(
    prepared: list[Prepared],
    drawn: list[Prepared],
    first: LoopResult,
    avoid_spec: AvoidanceSpec | None,
    report: avoid.Report,
    rerun: Callable[[list[Prepared]], LoopResult],
    check: Callable[[], None] | None = None,
) -> tuple[list[Prepared], LoopResult]:
    """The prepared characters and loop result after the animated check (the same objects when no part has a
    pair closer than their radii). `drawn`: the characters before avoidance (what a replan starts from);
    `rerun(characters)` runs those through the frame loop. Sets `report.animated_seconds` (this pass's own
    time, not the re-run's frames) and `report.replanned`; updates `report.delay_frames` of those kept."""
    if avoid_spec is None or not avoid_spec.enabled or not report.orders:
        return prepared, first
    t0 = time.perf_counter()
    out, raws, timed_out = list(prepared), list(first.raws), np.array(first.timed_out)
    network_s, loop_s = first.network_seconds, first.loop_seconds
    tracks = {k: animated_xz(raws[k], prepared[k].spec.scale) for order in report.orders for k in order}
    turns: dict[tuple[int, int], int] = {}  # a close pair -> how often one of it was planned again
    tried: dict[int, list[Prepared]] = {}  # character -> the plans it was given here
    for order in report.orders:  # pairs planned closer than their radii are the planner's (said, not tried)
        rank = {k: n for n, k in enumerate(order)}
        for k in order:
            for j in close_to(k, tracks[k], tracks, report):
                planned = apart(avoid.track_of(out[j], avoid_spec), avoid.track_of(out[k], avoid_spec))
                if rank[j] < rank[k] and planned < report.radii[j] + report.radii[k]:
                    turns[(j, k)] = 2
    for _ in range(ROUNDS):
        plans: dict[int, tuple[Prepared, float | None]] = {}
        for order in report.orders:
            plans.update(_replans(order, out, drawn, tracks, avoid_spec, report, (turns, tried), check))
        if not plans:
            break
        ks = sorted(plans)
        report.animated_seconds += time.perf_counter() - t0
        again = rerun([plans[k][0] for k in ks])
        t0 = time.perf_counter()
        network_s, loop_s = network_s + again.network_seconds, loop_s + again.loop_seconds
        new = {k: (raw, bool(t)) for k, raw, t in zip(ks, again.raws, again.timed_out)}
        for order in report.orders:
            for k in (k for k in order if k in new):  # rank order: each judged against those kept before it
                xz = animated_xz(new[k][0], out[k].spec.scale)
                fewer = len(close_to(k, xz, tracks, report)) < len(close_to(k, tracks[k], tracks, report))
                if fewer and (timed_out[k] or not new[k][1]):  # (a new plan that times out is not kept)
                    out[k], (raws[k], timed_out[k]), tracks[k] = plans[k][0], new[k], xz
                    delay = plans[k][1]
                    report.replanned += 1
                    if delay is None:
                        report.delay_frames.pop(k, None)
                    else:
                        report.delay_frames[k] = delay
    for order in report.orders:
        _say_left(order, out, tracks, report)
    report.animated_seconds += time.perf_counter() - t0
    return out, LoopResult(raws, timed_out, network_s, loop_s)


def _replans(order, out, drawn, tracks, avoid_spec, report, seen, check) -> dict:
    """New plans for the pairs of the part closer than their radii (at most MAX_REPLANS, by the pairs' rank):
    at a pair's first turn its lower-ranked one (it yielded), at its second the other (the one that drifted,
    perhaps), each clear of its neighbours' animated tracks widened by its own gap. A plan it was given before
    (kept or not) is not run again."""
    rank = {k: n for n, k in enumerate(order)}
    turns, tried = seen
    pairs = sorted(
        {(j, k) for k in order for j in close_to(k, tracks[k], tracks, report) if rank[j] < rank[k]},
        key=lambda jk: (rank[jk[1]], rank[jk[0]]),
    )
    pick: dict[int, list[int]] = {}  # who is planned again -> the frames of its meetings
    for j, k in pairs:
        turn = turns.get((j, k), 0)
        if turn >= 2 or (len(pick) >= MAX_REPLANS and (k, j)[turn] not in pick):
            continue
        turns[(j, k)] = turn + 1
        who = (k, j)[turn]
        pick.setdefault(who, []).append(_apart(tracks[j], tracks[k])[1])
    plans = {}
    for k, frames in pick.items():
        if check is not None:
            check()
        extra = gap_margin(out[k], tracks[k], avoid_spec, frames)
        got = _plan_again(k, out, drawn, tracks, avoid_spec, report, extra)
        if got is None or any(_same_plan(got[0], q) for q in [out[k], *tried.get(k, ())]):
            continue
        tried.setdefault(k, []).append(got[0])
        plans[k] = got
    return plans


def _plan_again(k, out, drawn, tracks, avoid_spec, report, extra: float):
    """`k` planned clear of its neighbours' animated tracks: a further yield on its current plan (within what
    is left of its delay budget; the rest of it stays as it was, clear of the others as planned), else from
    its drawn plan; each with the neighbours widened by `extra`, then by none. The first that can give way
    to all of them, else the one blocked by the fewest (the first of those). Returns (Prepared, its delay
    from the drawn plan or None) or None when nothing changes it."""
    had = report.delay_frames.get(k, 0.0)
    limit = avoid_spec.max_yield_seconds * INTERNAL_FPS
    left = dataclasses.replace(avoid_spec, max_yield_seconds=(limit - had) / INTERNAL_FPS)
    inner = sum(1 for sg in out[k].segments if sg.gait == "stand" and sg.start_cm > 0)
    on_current = limit - had > 12 and inner <= MAX_INNER_STANDS
    sources = ([(out[k], left)] if on_current else []) + [(drawn[k], avoid_spec)]
    best = None
    for p0, spec in sources:
        for margin in sorted({extra, 0.0}, reverse=True):
            others = [
                (j, Track(tracks[j], report.radii[j] + margin, avoid_spec.corridor_cm, followed=True))
                for j in report.neighbours[k]
            ]
            p, delay, blockers = avoid._resolve(p0, avoid.track_of(p0, spec), others, drawn, spec, around_still=True)
            if delay is None and p0 is out[k]:
                continue  # nothing to yield to, or no way to
            if p0 is out[k] and delay is not None:
                if p.path is drawn[k].path:
                    delay = ay.delay_frames(drawn[k].plan.distance_cm, p.plan.distance_cm)
                else:  # given sideways: the delays add up at most
                    delay += had
            if delay is not None and delay > limit:
                continue
            if best is None or len(blockers) < best[0]:
                best = (len(blockers), dataclasses.replace(p, warnings=list(p.warnings)), delay)
            if not blockers:
                return best[1:]
    return None if best is None else best[1:]


def _say_left(order, out, tracks, report) -> None:
    """Each pair of the part still closer than their radii, in both characters' warnings."""
    for n, k in enumerate(order):
        for j, (d, t) in sorted(close_to(k, tracks[k], tracks, report).items()):
            if order.index(j) < n:
                continue
            for a, b in ((k, j), (j, k)):
                note = (
                    f"avoidance: comes within {d:.0f} cm of {out[b].spec.id} at {t / 60:.1f} s, closer than their radii"
                )
                out[a] = dataclasses.replace(out[a], warnings=out[a].warnings + [note])
