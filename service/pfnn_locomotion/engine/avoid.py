"""Avoidance along the artist's paths (issue 18): before the frame loop, characters that would come closer
than the sum of their body radii give way along their own paths.

Per connected part of the interaction graph (`avoid_graph`), characters are planned in priority order
(higher `avoid_priority` first; ties in request order): each keeps the tracks of those planned before it
clear by `radius_i + radius_j + MARGIN_CM`. At its first conflict it yields: the delay that clears the
meeting is found on the original track (shifted in time), then realised in the plan as a slower stretch
before the meeting (small delays) or a stand segment a little before it (a stop and a wait), and the plan
is rebuilt by `plan.build_plan`, so the same acceleration limits, gait transitions and arrival bisection
apply; an arrival frame that can no longer be met is dropped and said in the character's warnings. A
head-on meeting on the same path gives sideways instead, within `corridor_cm`, when the request allows one.
Characters with no conflict keep their plans untouched (the same objects: results are byte-identical).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..client.contract import INTERNAL_FPS
from .avoid_graph import MARGIN_CM, Track, components, interaction_pairs, plan_xz, slack_frames
from .errors import RequestError
from .facing import ALONG_PATH, Directing
from .geometry import path as path_mod
from .plan import Plan, Segment, build_plan
from .prepare import Prepared
from .specs import AvoidanceSpec

# Conflicts one character resolves at most (each yield moves its first conflict past the last one).
MAX_YIELDS = 12
# A needed delay up to this (frames) is tried as a slower stretch first: braking to a stop and setting off
# again costs about speed / acceleration = 35 frames on its own at walking speed (plan.py's limit).
SLOW_MAX_FRAMES = 40
SLOW_SCALE = 0.6  # speed of a slower stretch, x the segment's; within the gaits' response curves (>= 0.6 walk)
# A stop is placed this far (network cm) before where the conflict begins, then farther back if that fails.
BACKOFFS_CM = (10.0, 40.0, 90.0)
# Extra delay (frames) added per retry when the rebuilt plan still meets the same character.
RETRY_STEP_FRAMES = 15
RETRIES = 4
# A sideways give ramps in and out over this much path (world cm) around the stretch where two pass.
CORRIDOR_RAMP_CM = 150.0
# A stop nearer the path start than this is made at the start itself: the plan needs room between two
# points of zero speed (it takes a stop a few grid samples of 2 cm long at least).
MIN_STOP_CM = 10.0
HEAD_ON_COS = -0.7  # directions closer to opposite than ~135 degrees meet head-on


@dataclasses.dataclass
class Report:
    """What avoidance did to a job: parts, yields, and the seconds it took."""

    seconds: float = 0.0
    parts: int = 0
    yielded: int = 0  # characters whose plan changed
    delay_frames: dict[int, float] = dataclasses.field(default_factory=dict)  # character -> largest delay


def radius_of(p: Prepared, avoid: AvoidanceSpec) -> float:
    """A character's body radius in world cm."""
    return p.spec.avoid_radius_cm or avoid.radius_cm * p.spec.scale


def track_of(p: Prepared, avoid: AvoidanceSpec, plan: Plan | None = None, path=None) -> Track:
    path = path or p.path
    plan = plan or p.plan
    return Track(plan_xz(path.xz, path.s, plan.distance_cm, p.spec.scale), radius_of(p, avoid), avoid.corridor_cm)


def apply(prepared: list[Prepared], avoid: AvoidanceSpec | None) -> tuple[list[Prepared], Report]:
    """The prepared characters with yields planned in (unchanged objects where there is nothing to avoid)."""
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
    for part in components(len(prepared), pairs):
        if len(part) < 2:
            continue
        report.parts += 1
        order = sorted(part, key=lambda i: (-prepared[i].spec.avoid_priority, i))
        fixed: dict[int, Track] = {}
        for k in order:
            others = [(j, fixed[j]) for j in sorted(nbrs.get(k, ())) if j in fixed]
            if others:
                out[k], delay = _resolve(prepared[k], tracks[k], others, prepared, avoid)
                if out[k] is not prepared[k]:
                    report.yielded += 1
                    report.delay_frames[k] = delay
                    tracks[k] = track_of(out[k], avoid)
            fixed[k] = tracks[k]
    report.seconds = time.perf_counter() - t0
    return out, report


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


def _first_conflict(xz: np.ndarray, radius: float, others, skip: set[int], margin: float = MARGIN_CM):
    """The earliest frame at which track `xz [T,2]` comes within `radius + r_j + margin` of another's track:
    `(frame, j, distance)` or None. `others` are `(j, Track)`; those in `skip` are ignored."""
    others = [(j, tr) for j, tr in others if j not in skip]
    if not others:
        return None
    n = max(len(xz), max(len(tr.xz) for _, tr in others))
    mine = Track(xz, radius).at(n)
    d = np.linalg.norm(np.stack([tr.at(n) for _, tr in others]) - mine[None], axis=-1)  # [J, n]
    thr = np.array([radius + tr.radius + margin for _, tr in others])[:, None]
    hit = d < thr
    if not hit.any():
        return None
    t = int(np.argmax(hit.any(0)))
    k = int(np.argmax(hit[:, t]))
    return t, others[k][0], float(d[k].min())


def _needed_shift(xz: np.ndarray, radius: float, others, t_c: int, t_pass: int, limit: int) -> int | None:
    """Frames to delay track `xz [T,2]` (a pure time shift, 5-frame steps) so it keeps clear of every track
    of `others` ((j, Track)) from a second before the meeting at frame `t_c` until it has passed the meeting
    place (frame `t_pass` of the unshifted track); None if no shift up to `limit` does."""
    n = len(xz)
    window = np.arange(max(t_c - 60, 0), min(max(t_pass, t_c + 1), n))
    horizon = n + limit
    theirs = np.stack([tr.at(horizon) for _, tr in others])  # [J, H, 2]
    thr = np.array([radius + tr.radius + MARGIN_CM for _, tr in others])[:, None]
    mine = xz[window][None]
    for shift in range(0, limit + 1, 5):
        d = np.linalg.norm(mine - theirs[:, window + shift], axis=-1)
        if (d >= thr).all():
            return shift
    return None


def _replan(p: Prepared, segments: list[Segment], path, directing) -> tuple[Plan, list[str]]:
    """The plan of `segments` along `path`; arrival frames avoidance has made impossible are dropped (the
    rest kept) and said."""
    settle = int(round(p.spec.settle_seconds * INTERNAL_FPS))
    notes: list[str] = []
    segs = list(segments)
    while True:
        try:
            plan = build_plan(path, segs, settle, p.spec.field, p.spec.output_fps, directing)
            return plan, notes
        except RequestError:
            k = max(i for i, s in enumerate(segs) if s.arrival_frame_60 is not None)
            asked = segs[k].arrival_frame_60 * p.spec.output_fps / INTERNAL_FPS  # type: ignore[operator]
            notes.append(f"segments[{segs[k].index}].arrival_frame {asked:.0f}")
            segs[k] = dataclasses.replace(segs[k], arrival_frame_60=None)
            segments[k] = segs[k]


def _split(segments: list[Segment], specs: list, at: float, length: float) -> int:
    """Split the segment (or gap) containing eased distance `at` on a path `length` long; returns the index of
    the piece starting at `at` (a gap becomes a walk segment from `at` to the next segment). Mutates
    `segments` and `specs` (new Segment objects: the originals are shared with the unchanged Prepared)."""
    for k, sg in enumerate(segments):
        if sg.gait != "stand" and abs(sg.start_cm - at) < 1e-6:
            return k
        if sg.gait != "stand" and sg.start_cm < at < sg.end_cm:
            head = dataclasses.replace(sg, end_cm=at, arrival_frame_60=None)
            tail = dataclasses.replace(sg, start_cm=at)
            segments[k : k + 1] = [head, tail]
            specs[k : k + 1] = [specs[k], specs[k]]
            return k + 1
    nxt = next((k for k, sg in enumerate(segments) if sg.start_cm >= at), len(segments))
    end = segments[nxt].start_cm if nxt < len(segments) else length
    segments.insert(nxt, Segment(gait="walk", start_cm=at, end_cm=end, index=-1))
    specs.insert(nxt, ALONG_PATH)
    return nxt


def _with_yield(
    p: Prepared, path, segments: list[Segment], directing, kind: str, at: float, frames: float, length: float
):
    """Segments (and facings) with a yield: `kind` "stand" waits `frames` at eased distance `at`; "slow"
    runs the stretch `[at - length, at]` at SLOW_SCALE."""
    segs = list(segments)
    d = directing or Directing(specs=tuple(ALONG_PATH for _ in segs))
    specs = list(d.specs)
    total = float(path.length)
    if kind == "stand":
        for k, sg in enumerate(segs):  # a stand already there: wait longer
            if sg.gait == "stand" and abs(sg.start_cm - at) < 1e-6:
                segs[k] = dataclasses.replace(sg, stand_frames=sg.stand_frames + int(round(frames)))
                return segs, dataclasses.replace(d, specs=tuple(specs))
        k = _split(segs, specs, at, total)
        segs.insert(k, Segment(gait="stand", start_cm=at, end_cm=at, stand_frames=int(round(frames)), index=-1))
        specs.insert(k, specs[k - 1] if k else ALONG_PATH)
    else:
        k0 = _split(segs, specs, max(at - length, 1.0), total)
        k1 = _split(segs, specs, at, total)
        for k in range(k0, k1):
            if segs[k].gait != "stand":
                segs[k] = dataclasses.replace(segs[k], speed_scale=segs[k].speed_scale * SLOW_SCALE)
    return segs, dataclasses.replace(d, specs=tuple(specs))


def _corridor_path(p: Prepared, avoid: AvoidanceSpec, s_meet: float, half: float, side: float):
    """The eased path given sideways by up to `corridor_cm` (world) around eased distance `s_meet` (network
    cm), a plateau `half` wide each side and smooth ramps; returns `(path, map old distance -> new)`."""
    sc = p.spec.scale
    path = p.path
    s = path.s
    ramp = CORRIDOR_RAMP_CM / sc
    rise = np.clip((s - (s_meet - half - ramp)) / ramp, 0, 1)
    fall = np.clip(((s_meet + half + ramp) - s) / ramp, 0, 1)
    ends = np.clip(np.minimum(s, path.length - s) / ramp, 0, 1)  # the drawn start and end stay put
    w = np.minimum(rise, fall) * ends
    w = w * w * (3 - 2 * w)  # smoothstep
    right = np.stack([-path.tangent[:, 1], path.tangent[:, 0]], -1)
    moved = path.xz + side * (avoid.corridor_cm / sc) * w[:, None] * right
    cum = path_mod.polyline_length(moved)
    pts, s_new = path_mod.resample(moved)
    tan = np.gradient(pts, axis=0)
    tan = tan / np.maximum(np.linalg.norm(tan, axis=-1, keepdims=True), 1e-12)
    orig_at = np.interp(s_new, cum, path.original_at)
    new = path_mod.EasedPath(xz=pts, s=s_new, tangent=tan, radius_cm=path.radius_cm, original_at=orig_at)
    return new, (lambda d: float(np.interp(d, s, cum)))


def _direction(xz: np.ndarray, t: int) -> np.ndarray:
    """Unit direction of motion of a track `xz [T,2]` around frame `t` (zero when standing)."""
    t = min(t, len(xz) - 1)
    a, b = xz[max(t - 8, 0)], xz[min(t + 8, len(xz) - 1)]
    v = b - a
    n = np.linalg.norm(v)
    return v / n if n > 1e-6 else np.zeros(2)


def _resolve(p: Prepared, track: Track, others, prepared: list[Prepared], avoid: AvoidanceSpec):
    """Plan `p` clear of the fixed tracks `others` ((j, Track)); returns the new Prepared (the same object
    when nothing had to change) and its largest delay (plan frames)."""
    r = track.radius
    limit = int(round(avoid.max_yield_seconds * INTERNAL_FPS))
    segs, directing, path, plan = list(p.segments), p.directing, p.path, p.plan
    xz = track.xz
    orig_dist = p.plan.distance_cm
    warnings: list[str] = []
    skip: set[int] = set()
    changed = bumped = False
    for _ in range(MAX_YIELDS):
        c = _first_conflict(xz, r, others, skip)
        if c is None:
            break
        t_c, j, _ = c
        other = dict(others)[j]
        thr = r + other.radius + MARGIN_CM
        s_c = float(plan.distance_cm[min(t_c, plan.frames - 1)])
        head_on = float(_direction(xz, t_c) @ _direction(other.xz, t_c)) < HEAD_ON_COS
        if head_on and avoid.corridor_cm > 0 and not bumped:
            near = np.linalg.norm(other.at(len(xz)) - xz, axis=-1)
            t_m = int(np.argmin(near))
            s_m = float(plan.distance_cm[min(t_m, plan.frames - 1)])
            path2, remap = _corridor_path(p, avoid, s_m, (thr + 40.0) / p.spec.scale, 1.0)
            segs = [dataclasses.replace(sg, start_cm=remap(sg.start_cm), end_cm=remap(sg.end_cm)) for sg in segs]
            orig_dist = np.array([remap(d) for d in orig_dist])
            plan, notes = _replan(p, segs, path2, directing)
            path, bumped, changed = path2, True, True
            warnings += _arrival_notes(notes, prepared[j].spec.id)
            xz = plan_xz(path.xz, path.s, plan.distance_cm, p.spec.scale)
            continue
        best, best_at = None, s_c + 1.0  # a yield must move the first conflict further along the path
        live = [(i, tr) for i, tr in others if i not in skip]
        t_pass = int(np.searchsorted(plan.distance_cm, s_c + 2 * thr / p.spec.scale))
        shift = _needed_shift(xz, r, live, t_c, t_pass, limit)
        if shift is not None and t_c > 0:
            for kind, at, frames, length in _candidates(plan, s_c, shift, t_c):
                for retry in range(RETRIES):
                    extra = retry * RETRY_STEP_FRAMES
                    segs2, dir2 = _with_yield(p, path, segs, directing, kind, at, frames + extra, length + extra * 1.8)
                    plan2, notes = _replan(p, segs2, path, dir2)
                    if _delay(orig_dist, plan2.distance_cm) > limit:
                        break
                    xz2 = plan_xz(path.xz, path.s, plan2.distance_cm, p.spec.scale)
                    c2 = _first_conflict(xz2, r, others, skip)
                    at_c2 = np.inf if c2 is None else float(plan2.distance_cm[min(c2[0], plan2.frames - 1)])
                    if at_c2 > best_at:
                        best, best_at = (segs2, dir2, plan2, xz2, notes), at_c2
                    if c2 is None or c2[1] != j or at_c2 > s_c + 2 * thr / p.spec.scale:
                        break  # this one is cleared (longer waits would not do better)
                if best_at > s_c + 2 * thr / p.spec.scale:
                    break
        if best is None:
            skip.add(j)  # cannot give way to this one: keep the plan and say so if they would touch
            if _first_conflict(xz, r, [(j, other)], set(), margin=0.0) is not None:
                warnings.append(
                    f"avoidance: cannot give way to {prepared[j].spec.id} (they come closer than their radii)"
                )
            continue
        segs, directing, plan, xz, notes = best
        changed = True
        warnings += _arrival_notes(notes, prepared[j].spec.id)
    if not changed:
        return (p if not warnings else dataclasses.replace(p, warnings=p.warnings + warnings)), 0.0
    done = dataclasses.replace(p, path=path, plan=plan, segments=segs, directing=directing)
    done.warnings = p.warnings + warnings
    return done, _delay(orig_dist, plan.distance_cm)


def _arrival_notes(notes: list[str], other_id: str) -> list[str]:
    return [f"avoidance: {n} cannot be met while giving way to {other_id}; dropped" for n in notes]


def _candidates(plan: Plan, s_c: float, shift: int, t_c: int):
    """Ways to lose `shift` frames before eased distance `s_c` (reached at frame `t_c`), gentlest first:
    `(kind, at, frames, length)`."""
    t = min(t_c, plan.frames - 1)
    v = float(np.mean(np.diff(plan.distance_cm[max(t - 30, 0) : t + 1]))) if t > 1 else 0.0
    if 0 < shift <= SLOW_MAX_FRAMES and v > 0.5:
        length = shift * v * SLOW_SCALE / (1 - SLOW_SCALE)
        if s_c - length > 20.0:
            yield ("slow", s_c - BACKOFFS_CM[0], shift, length)
    stop_cost = v / 0.05 if v > 0 else 0.0  # braking and setting off again, frames (plan's acceleration)
    for back in BACKOFFS_CM:
        at = s_c - back
        if at > MIN_STOP_CM:
            yield ("stand", at, max(shift - 0.5 * stop_cost, 10.0), 0.0)
    yield ("stand", 0.0, float(shift), 0.0)  # wait at the start (the plan stands there already)


def _delay(orig: np.ndarray, new: np.ndarray) -> float:
    """The largest |delay| (frames) of plan distances `new [T']` against `orig [T]`: per frame, how far in
    time the original plan was from being where the new one is (0 where it was there at that frame; before
    its start and after its end the original stands at its ends)."""
    t = np.arange(len(new), dtype=np.float64)
    lo = np.searchsorted(orig, new - 1e-6, "left").astype(np.float64)  # first original frame there
    hi = np.searchsorted(orig, new + 1e-6, "right").astype(np.float64) - 1  # last original frame there
    lo[new <= orig[0] + 1e-6] = -np.inf
    hi[new >= orig[-1] - 1e-6] = np.inf
    d = np.where(t < lo, lo - t, np.where(t > hi, t - hi, 0.0))
    return float(d.max()) if len(d) else 0.0
