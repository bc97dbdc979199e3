"""How a yield is written into a character's plan (engine/avoid.py decides where and how long): a stand or a
slower stretch inserted into its gait segments (the sideways give is `avoid_give`), the replan through
`plan.build_plan` (arrival frames it makes impossible dropped and said), and the delay it costs."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..client.contract import INTERNAL_FPS
from .errors import RequestError
from .facing import ALONG_PATH, Directing
from .plan import Plan, PlanTooLong, Segment, build_plan
from .prepare import Prepared

SLOW_SCALE = 0.6  # speed of a slower stretch, x the segment's; within the gaits' response curves (>= 0.6 walk)
# A stop nearer the path start than this is made at the start itself: the plan needs room between two
# points of zero speed (it takes a stop a few grid samples of 2 cm long at least).
MIN_STOP_CM = 10.0
PLAN_ACCEL_CM = 0.05  # the plan's acceleration, cm per frame per frame


def speed_before(distance_cm: np.ndarray, t: int) -> float:
    """The plan's speed (cm per frame) over the 30 frames before frame `t`."""
    return float(np.mean(np.diff(distance_cm[max(t - 30, 0) : t + 1]))) if t > 1 else 0.0


def stop_frames(v: float) -> float:
    """Frames that braking from speed `v` (cm per frame) to a stand and setting off again cost (the plan's
    acceleration)."""
    return v / PLAN_ACCEL_CM if v > 0 else 0.0


def most_frames(p: Prepared) -> int:
    """The most frames a plan of `p` rebuilt with yields may take: twice its own and a minute (every delay
    budget is far less), so a yield can never cost memory out of proportion to the character."""
    return 2 * p.plan.frames + 60 * INTERNAL_FPS


def replan(p: Prepared, segments: list[Segment], path, directing) -> tuple[Plan, list[str]]:
    """The plan of `segments` along `path`; arrival frames avoidance has made impossible are dropped (the
    rest kept) and said. Raises PlanTooLong past `most_frames(p)` (a yield that long is past any delay
    budget: the callers drop it)."""
    settle = int(round(p.spec.settle_seconds * INTERNAL_FPS))
    notes: list[str] = []
    segs = list(segments)
    while True:
        try:
            plan = build_plan(path, segs, settle, p.spec.field, p.spec.output_fps, directing, most_frames(p))
            return plan, notes
        except PlanTooLong:
            raise
        except RequestError:
            k = max(i for i, s in enumerate(segs) if s.arrival_frame_60 is not None)
            asked = segs[k].arrival_frame_60 * p.spec.output_fps / INTERNAL_FPS  # type: ignore[operator]
            notes.append(f"segments[{segs[k].index}].arrival_frame {asked:.0f}")
            segs[k] = dataclasses.replace(segs[k], arrival_frame_60=None)
            segments[k] = segs[k]


def replan_within(p: Prepared, segments: list[Segment], path, directing) -> tuple[Plan, list[str]] | None:
    """`replan`, or None when the plan would be longer than `most_frames(p)` (a yield past any budget)."""
    try:
        return replan(p, segments, path, directing)
    except PlanTooLong:
        return None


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


def with_yield(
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


def direction(xz: np.ndarray, t: int) -> np.ndarray:
    """Unit direction of motion of a track `xz [T,2]` around frame `t` (zero when standing)."""
    t = min(t, len(xz) - 1)
    a, b = xz[max(t - 8, 0)], xz[min(t + 8, len(xz) - 1)]
    v = b - a
    n = np.linalg.norm(v)
    return v / n if n > 1e-6 else np.zeros(2)


def arrival_notes(notes: list[str], other_id: str) -> list[str]:
    return [f"avoidance: {n} cannot be met while giving way to {other_id}; dropped" for n in notes]


def delay_frames(orig: np.ndarray, new: np.ndarray) -> float:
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
