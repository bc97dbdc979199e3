"""What a request will give, without the network (the PlanAnimate call, issue 16): from each character's
plan, its output frame count, when each segment starts and ends, and the frames each segment's end can be
reached in (the range its arrival frame may take). Cheap: validation and `prepare` only.

The frame loop stops when the plan has ended and the root has arrived, and its clock holds while the root
lags (`controller.py`), so the result is the plan's length plus a few frames. Measured on the benchmark
scenes (result - plan, 60 fps): +1..+4 on flat ground, -1 with a jump, +8 on a 30% slope, +10 with arrival
frames (the corrected second run). The estimate adds the typical `FRAME_BIAS_60` and says how far off it may
be (`frame_tolerance`, output frames): 2 in the common case, more where the measurements say so
(`tests/test_estimate.py` checks every scene).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import layout
from .plan import solve_speed_scales
from .prepare import Prepared

FRAME_BIAS_60 = 3  # the clock's typical hold (60 fps frames), see the module docstring
TOLERANCE_60 = {"flat": 2, "jump": 4, "terrain": 6, "arrival": 8}  # |result - estimate| bounds, 60 fps frames
REACHED_CM = 1.0  # a distance along the path counts as reached this close


@dataclasses.dataclass
class SegmentEstimate:
    segment: int  # index in the request
    start_frame: float  # output frames from the character's first frame
    end_frame: float
    earliest_end_frame: float  # moving segments: the range its arrival frame may take; 0 for a stand
    latest_end_frame: float


@dataclasses.dataclass
class CharacterEstimate:
    id: str
    fps: int
    frame_count: int
    frame_tolerance: int
    segments: list[SegmentEstimate]


def output_frames(frames_60: int, fps: int) -> int:
    """How many output frames `frames_60` frames at 60 fps resample to (as `finish.resample`)."""
    return int(np.floor((frames_60 - 1) * fps / float(layout.INTERNAL_FPS))) + 1


def _first_at(distance: np.ndarray, d: float) -> float:
    """Fractional plan frame at which the planned distance `[T]` first reaches `d`."""
    hit = np.flatnonzero(distance >= d - REACHED_CM)
    return float(hit[0]) if hit.size else float(len(distance) - 1)


def _last_at(distance: np.ndarray, d: float) -> float:
    """The last plan frame still within reach of `d` (a stand: the frame it sets off)."""
    hit = np.flatnonzero(distance <= d + REACHED_CM)
    return float(hit[-1]) if hit.size else 0.0


def frame_tolerance(p: Prepared, flat_ground: bool) -> int:
    """How far (output frames) the result's frame count may be from the estimate, by what the measurements
    found harder to predict: arrival frames, uneven ground, jumps."""
    kinds = ["flat"]
    if any(s.arrival_frame_60 is not None for s in p.segments):
        kinds.append("arrival")
    if not flat_ground:
        kinds.append("terrain")
    if any(s.gait == "jump" for s in p.segments):
        kinds.append("jump")
    worst = max(TOLERANCE_60[k] for k in kinds)
    return max(2, int(np.ceil(worst * p.spec.output_fps / layout.INTERNAL_FPS)))


def estimate_character(p: Prepared, flat_ground: bool = True) -> CharacterEstimate:
    """One prepared character's estimate (its plan, no frame loop); `flat_ground`: the terrain is flat."""
    fps = p.spec.output_fps
    k = fps / float(layout.INTERNAL_FPS)
    settle = int(round(p.spec.settle_seconds * layout.INTERNAL_FPS))
    ranges: dict = {}
    solve_speed_scales(p.path, p.segments, settle, p.spec.field, fps, p.directing, ranges)
    dist = p.plan.distance_cm
    out = []
    for seg in p.segments:
        start = _first_at(dist, seg.start_cm)
        end = _last_at(dist, seg.end_cm) if seg.gait == "stand" else _first_at(dist, seg.end_cm)
        lo, hi = ranges.get(seg.index, (0.0, 0.0))
        out.append(SegmentEstimate(seg.index, start * k, end * k, lo * k, hi * k))
    frames = output_frames(p.plan.frames + FRAME_BIAS_60, fps)
    return CharacterEstimate(p.spec.id, fps, frames, frame_tolerance(p, flat_ground), out)
