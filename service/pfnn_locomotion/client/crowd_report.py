"""A crowd from a DCC (issue 18): every selected character with its own curve in one `AnimateRequest`, and
the avoidance report of its result, for people. Plain Python (no numpy): shared by the Blender add-on and the
Maya client, as `quality` is.

`combine_requests` joins one-character requests (`request_build.build_animate_request`) into one, with the
avoidance options and each character's priority; `avoidance_report` measures the result: per character the
delay avoidance cost (the engine's, `QualityReport.yield_delay_seconds`: no `PlanAnimate` needed), the closest
other character, and the avoidance warnings (an arrival frame it made impossible); over the crowd the
minimum separation of the roots and the pairs that came closer than the sum of their radii (collisions, the
quality table's `collisions`). `report_lines` puts it in lines, a one-line verdict first.
"""

from __future__ import annotations

import dataclasses
import math
import re

from . import contract
from .errors import explain_error

DEFAULT_RADIUS_CM = 30.0  # AvoidanceOptions.radius_cm = 0 (the engine's default body radius at scale 1)
AVOID_PREFIX = "avoidance:"  # the engine's avoidance warnings start with this


def combine_requests(pb2, requests, *, avoidance: bool = True, corridor_cm: float = 0.0, priorities=None, radii=None):
    """One `AnimateRequest` holding the characters of `requests` (one-character requests, in order; the first
    one's terrain), avoidance on or off (`corridor_cm`: the sideways give for head-on meetings), and each
    character's `priorities[i]` (higher keeps its way) and `radii[i]` (body radius, world cm; 0 = 30 x scale)."""
    out = pb2.AnimateRequest()
    ids = set()
    for i, req in enumerate(requests):
        for ch in req.characters:
            if ch.id in ids:
                raise ValueError(f"two characters are called '{ch.id}': rename one (the result is matched by name)")
            ids.add(ch.id)
            added = out.characters.add()
            added.CopyFrom(ch)
            if priorities is not None:
                added.avoid_priority = int(priorities[i])
            if radii is not None and radii[i]:
                added.avoid_radius_cm = float(radii[i])
    if requests and requests[0].HasField("terrain"):
        out.terrain.CopyFrom(requests[0].terrain)
    out.avoidance.enabled = bool(avoidance)
    if corridor_cm:
        out.avoidance.avoid_corridor_cm = float(corridor_cm)
    return out


def explain_crowd_error(err: BaseException, target: str, settings_hint: str, names) -> str:
    """A server error on a crowd request, the character named (`names[i]` for `characters[i]`) and the field
    as the artist reads it ("Character 'B': The server rejected gait segment 1: arrival_frame: ...")."""
    field = getattr(err, "field", "") or ""
    m = re.match(r"^characters\[(\d+)\]", field)
    text = explain_error(err, target, settings_hint)
    if m is None or int(m.group(1)) >= len(names):
        return text
    label = contract.field_label(field)
    reason = getattr(err, "details", "") or str(err)
    reason = reason[len(field) + 2 :] if reason.startswith(field + ": ") else reason
    return f"Character '{names[int(m.group(1))]}': the server rejected {label}: {reason}. The scene is unchanged"


@dataclasses.dataclass
class CharacterAvoidance:
    id: str
    delay_s: float  # how far behind its plan without avoidance (seconds; the engine's yield_delay_seconds)
    yielded: bool  # it gave way (delayed past the plan's tolerance, or avoidance said something about it)
    closest_id: str  # the other character it came closest to
    closest_cm: float
    collisions: int  # other characters it came closer to than the sum of their radii
    warnings: list  # avoidance's warnings (e.g. an arrival frame made impossible)
    verdict: str  # its quality report's verdict


@dataclasses.dataclass
class AvoidanceReport:
    enabled: bool
    characters: list  # CharacterAvoidance, in request order
    min_separation_cm: float  # the closest two roots ever get
    min_pair: tuple  # (id, id) of that closest pair
    collisions: list  # (id, id, frames) of the pairs closer than their radii
    verdict: str = ""


def _ground_roots(result) -> list:
    r = result.root_position_cm
    return [(r[3 * f], r[3 * f + 2]) for f in range(len(r) // 3)]


def _radius(request, i: int) -> float:
    ch = request.characters[i]
    base = request.avoidance.radius_cm or DEFAULT_RADIUS_CM
    return ch.avoid_radius_cm or base * (ch.scale or 1.0)


def avoidance_report(request, response, plan=None) -> AvoidanceReport:
    """What avoidance did in `response` to the characters of `request` (every character starts on the same
    frame, as a DCC crowd does). Delays are each result's `quality.yield_delay_seconds` (the engine's: how far
    behind its plan without avoidance it is); from a server that does not send it, the arrival against `plan`
    (the server's `PlanResponse` of the request), or 0 without one."""
    n = len(response.characters)
    enabled = request.avoidance.enabled if request.avoidance.HasField("enabled") else n >= 2
    roots = [_ground_roots(r) for r in response.characters]
    frames = max((len(r) for r in roots), default=0)
    for r in roots:  # a finished character stands where it ended
        r.extend([r[-1]] * (frames - len(r)) if r else [])
    xs = [[p[0] for p in r] for r in roots]
    zs = [[p[1] for p in r] for r in roots]
    boxes = [(min(x), max(x), min(z), max(z)) if x else (0.0, 0.0, 0.0, 0.0) for x, z in zip(xs, zs)]
    ids = [r.id for r in response.characters]
    closest = [(math.inf, "")] * n
    hits = [0] * n
    collisions = []
    for i in range(n):
        for j in range(i + 1, n):
            limit = _radius(request, i) + _radius(request, j)
            a, b = boxes[i], boxes[j]
            gap = math.hypot(max(0.0, a[0] - b[1], b[0] - a[1]), max(0.0, a[2] - b[3], b[2] - a[3]))
            if gap >= limit and gap >= closest[i][0] and gap >= closest[j][0]:
                continue  # never nearer than their tracks' boxes: neither a collision nor a new closest
            d2_min, close, limit2 = math.inf, 0, limit * limit
            for ax, az, bx, bz in zip(xs[i], zs[i], xs[j], zs[j]):
                d2 = (ax - bx) * (ax - bx) + (az - bz) * (az - bz)
                if d2 < d2_min:
                    d2_min = d2
                close += d2 < limit2
            d_min = math.sqrt(d2_min)
            if close:
                collisions.append((ids[i], ids[j], close))
                hits[i] += 1
                hits[j] += 1
            if d_min < closest[i][0]:
                closest[i] = (d_min, ids[j])
            if d_min < closest[j][0]:
                closest[j] = (d_min, ids[i])
    k_best = min(range(n), key=lambda k: closest[k][0], default=-1)
    best = closest[k_best][0] if n > 1 else math.inf
    best_pair = tuple(sorted((ids[k_best], closest[k_best][1]), key=ids.index)) if n > 1 else ("", "")
    planned = {c.id: c for c in plan.characters} if plan is not None else {}
    chars = []
    for k, r in enumerate(response.characters):
        p = planned.get(r.id)
        if r.HasField("quality") and r.quality.HasField("yield_delay_seconds"):  # the engine's own
            delay = float(r.quality.yield_delay_seconds)
        else:  # a server that does not say: arrival against the plan
            late = (r.frame_count - p.frame_count) if p is not None else 0
            delay = late / r.fps if p is not None and late > p.frame_tolerance and r.fps else 0.0
        notes = [w for w in r.warnings if w.startswith(AVOID_PREFIX)]
        verdict = r.quality.verdict if r.HasField("quality") else ""
        chars.append(
            CharacterAvoidance(
                r.id, delay, delay > 0 or bool(notes), closest[k][1], closest[k][0], hits[k], notes, verdict
            )
        )
    report = AvoidanceReport(enabled, chars, best, best_pair, collisions)
    report.verdict = _verdict(report)
    return report


def _verdict(rep: AvoidanceReport) -> str:
    n = len(rep.characters)
    sep = f"closest {rep.min_separation_cm:.0f} cm ({' / '.join(rep.min_pair)})" if n > 1 else "one character"
    gave = [c for c in rep.characters if c.yielded]
    warned = sum(len(c.warnings) for c in rep.characters)
    problems = []
    if rep.collisions:
        problems.append(f"{len(rep.collisions)} pair(s) closer than their radii")
    if warned:
        problems.append(f"{warned} avoidance warning(s)")
    checked = [c for c in rep.characters if c.verdict.startswith("Check")]
    if checked:
        problems.append(f"{len(checked)} character(s) to check")
    state = "avoidance on" if rep.enabled else "avoidance off"
    yields = f"{len(gave)} gave way" if rep.enabled else "no yields"
    if problems:
        return f"Check: {n} characters, {state}: " + "; ".join(problems) + f"; {sep}"
    return f"Good: {n} characters, {state}, no collisions, {sep}, {yields}"


def report_lines(rep: AvoidanceReport) -> list[str]:
    """The report as lines for a panel: the verdict, then a line per character and per collision/warning."""
    lines = [rep.verdict]
    for c in rep.characters:
        how = f"gave way, arrives {c.delay_s:.1f} s later" if c.yielded else "kept its pace"
        near = f"closest {c.closest_cm:.0f} cm to {c.closest_id}" if c.closest_id else "alone"
        hit = f", {c.collisions} collision(s)" if c.collisions else ""
        lines.append(f"{c.id}: {how}; {near}{hit}; {c.verdict or 'no quality report'}")
    lines.extend(f"collision: {a} and {b} closer than their radii on {f} frames" for a, b, f in rep.collisions)
    lines.extend(f"warning ({c.id}): {w}" for c in rep.characters for w in c.warnings)
    return lines
