"""What a request will give, without the network (the PlanAnimate call, issue 16): from each character's
plan, its output frame count, when each segment starts and ends, and the frames each segment's end can be
reached in (the range its arrival frame may take). Cheap: validation and `prepare` only.

The frame loop stops on the frame its plan clock reaches the plan's last frame (`plan.frames - 1` frames)
once the root has arrived; the clock holds while the root lags (`controller.py`), so the result is that plus
the frames held. Where they are held, measured on the benchmark scenes and on straight paths of 3-16 m
(result - (plan - 1), 60 fps):
- at the path end, by the gait arriving there and the stretch since the last stand (`STOP_HOLD_60`): walk
  1 under 6 m, 2-5 over (4), crouch 0-3 (1), jog 0, a walk from a stand on the way one more
  (`AFTER_STAND_HOLD_60`); none
  when the character turns in place after arriving (its loop ends with the plan) and none at stands on the
  way (the clock waits there inside the stand's own frames);
- walking backwards the network is slower than planned: the clock is simulated with the root at the
  network's backward walk (`BACKWARD_SPEED_CM`, reached over `BACKWARD_RESPONSE_FRAMES`), held while more
  than `LAG_HOLD_CM` behind (`_lag_held_frames`), and at the end it waits its full `ARRIVE_HOLD_FRAMES`
  (the network stops short): 0-2 frames on 3-10 m walks;
- facing a fixed direction or a target 45 degrees or more off the path, the stop takes longer, most at
  90 degrees (`OFF_PATH_HOLD_60` by the angle at the stop, measured on 4-15 m strafes: 0-7 at 45-70, 13-28
  at 80-100; face_target 32, 12 over the table): tolerance 16 up to 105 degrees; from there on the network
  may stop short and the clock wait up to its full `ARRIVE_HOLD_FRAMES` (measured 7-51 at 110-126, 120 at
  143): tolerance 120 (shown approximate);
- arrival frames (the corrected second run) and slopes are not modelled: the hold there is the lag the
  root has when the stand comes in, the phase of the clock's catch-up oscillation after the network's
  transients (docs/engine.md, "What it cannot know"); their tolerances say so (ramps steeper than
  `STEEP_DEG` more).
`frame_tolerance` (output frames) is the largest |result - estimate| measured for the kinds a character
has; `tests/test_estimate.py` checks the scenes in-process.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import facing, gaits, layout
from .controller import ARRIVE_HOLD_FRAMES, LAG_HOLD_CM
from .loop import ARRIVED_CM
from .plan import solve_speed_scales
from .prepare import Prepared

# Frames held at the path end, by gait, after a stretch (from the last stand) shorter / longer than
# LONG_STRETCH_CM at network size (measured on straight paths of 3-16 m: walk 1 / 2-5, crouch 0-2 / 0-3)
STOP_HOLD_60 = {"walk": (1, 4), "crouch": (1, 1), "jog": (0, 0), "jump": (0, 0)}
LONG_STRETCH_CM = 600.0
# ...one more walking a stretch that starts from a stand on the way (measured on 2-3 m walks, a 3 s stand, then
# 2-5.5 m: -1 to 4 frames over the walk's hold, mean 1.4; the stand_still scene 2)
AFTER_STAND_HOLD_60 = {"walk": 1}
# ...facing a fixed direction or a target off the path, by the angle off it at the stop (degrees; measured)
OFF_PATH_DEG = (45.0, 69.0, 80.0, 90.0, 100.0, 112.0, 126.0, 135.0, 180.0)
OFF_PATH_HOLD_60 = (3.0, 3.0, 18.0, 22.0, 15.0, 10.0, 7.0, 10.0, 10.0)
# The network walking backwards: at most this fast (cm per 60 fps frame, network size; the plan's walk is
# 1.76), reached with this time constant (frames). Fitted to the clock's lag holds on 3, 4, 6 and 8 m walks
# (measured 31, 36, 47, 60; modelled 30, 36, 47, 59; the first hold at plan frame 60, modelled 57).
BACKWARD_SPEED_CM, BACKWARD_RESPONSE_FRAMES = 1.6, 45.0
MOVING_CM = 0.05  # planned cm/frame above which a character counts as moving along the path
SIDEWAYS_RAD, BACKWARD_RAD = np.radians(45.0), np.radians(135.0)  # facing this far off the path
AWAY_RAD = np.radians(105.0)  # ...and from this far off, the stop hold is unpredictable (tolerance "away")
# |result - estimate| bounds (60 fps frames) per kind, the largest measured (module docstring)
TOLERANCE_60 = {
    "flat": 2,
    "jump": 4,
    "terrain": 6,
    "steep": 16,
    "arrival": 16,
    "sideways": 16,
    "away": 120,
    "backward": 3,
}
# Ramps steeper than this (degrees, over SLOPE_WINDOW_CM along the path) are "steep": the network slows on
# them and the clock's catch-up overshoots after, so the stop's lag is the network's (measured on ramps up
# to a plateau: 10-25 degrees 0-1 frames, 30: 4-5, 35: 11)
STEEP_DEG, SLOPE_WINDOW_CM = 32.0, 50.0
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


def facing_off_path(p: Prepared) -> np.ndarray:
    """Per plan frame `[T]`, how far (rad, 0..pi) the planned facing is from the path's direction there
    while moving (0 while standing or turning on the spot)."""
    plan = p.plan
    if plan.facing is None:
        return np.zeros(plan.frames)
    moving = np.gradient(plan.distance_cm) > MOVING_CM
    idx = np.clip(np.round(plan.distance_cm / p.path.spacing).astype(np.int64), 0, len(p.path.xz) - 1)
    tangent = p.path.tangent[idx, 0] + 1j * p.path.tangent[idx, 1]
    pos = p.path.xz[idx, 0] + 1j * p.path.xz[idx, 1]
    f = plan.facing
    a = facing.directions(f.kind_a, f.param_a, tangent, pos)
    b = facing.directions(f.kind_b, f.param_b, tangent, pos)
    return np.where(moving, np.abs(np.angle(facing.blend(a, b, f.w) / tangent)), 0.0)


def _lag_held_frames(p: Prepared, speed_cap: np.ndarray, response_frames: float) -> int:
    """Frames the plan clock holds for a root that follows the plan but moves at most `speed_cap [T]`
    cm/frame (by plan frame), its speed following what it is asked with a time constant of
    `response_frames`, by the controller's rule: held while more than LAG_HOLD_CM behind (the wait
    at the stop is counted by the caller)."""
    d, T = p.plan.distance_cm, p.plan.frames
    planned = np.diff(d, append=d[-1])
    tau, root, speed, held = 0, 0.0, 0.0, 0
    while tau < T - 1 and held < 3 * T:
        speed += (min(max(planned[tau] + (d[tau] - root), 0.0), speed_cap[tau]) - speed) / response_frames
        root = min(root + speed, d[-1])
        hold = d[tau + 1] - root > LAG_HOLD_CM
        held += hold
        tau += 0 if hold else 1
    return held


def walks_backward(p: Prepared, off_path: np.ndarray) -> np.ndarray:
    """Per plan frame `[T]`: moving with a FACING_BACKWARD segment's facing (mostly) in force."""
    f = p.plan.facing
    if f is None:
        return np.zeros(p.plan.frames, bool)
    kind = np.where(f.w < 0.5, f.kind_a, f.kind_b)
    return (kind == facing.BACKWARD) & (off_path > BACKWARD_RAD)


def estimated_frames_60(p: Prepared, off_path: np.ndarray) -> int:
    """The frame count (60 fps) the loop will give: the plan's, minus the last frame, plus the held frames
    (module docstring)."""
    segs = [s for s in p.segments if s.gait != "stand" and s.start_cm < s.end_cm]
    turns_at_end = p.directing is not None and p.directing.end is not None
    backward = walks_backward(p, off_path)
    held = 0
    if segs and not turns_at_end:
        last = segs[-1]
        moving = np.flatnonzero(np.diff(p.plan.distance_cm) > 0)
        at_end = moving[-1] if moving.size else 0
        stands = [sg.start_cm for sg in p.segments if sg.gait == "stand" and sg.stand_frames > 0]
        stretch_start = max([0.0] + [c for c in stands if c < p.path.length - ARRIVED_CM])
        stretch = p.path.length - stretch_start
        if backward[at_end]:
            # walking backwards the network stops short of the end (more than ARRIVE_HOLD_CM): the clock
            # waits its full ARRIVE_HOLD_FRAMES (measured 120 on 3, 4, 6 and 8 m)
            held += ARRIVE_HOLD_FRAMES
        elif off_path[at_end] <= SIDEWAYS_RAD:
            held += STOP_HOLD_60[last.gait][int(stretch >= LONG_STRETCH_CM)]
            held += AFTER_STAND_HOLD_60.get(last.gait, 0) if stretch_start > 0 else 0
        else:
            held += int(round(np.interp(np.degrees(off_path[at_end]), OFF_PATH_DEG, OFF_PATH_HOLD_60)))
    if backward.any():
        held += _lag_held_frames(p, np.where(backward, BACKWARD_SPEED_CM, np.inf), BACKWARD_RESPONSE_FRAMES)
    return p.plan.frames - 1 + held


def steepest_deg(p: Prepared, terrain) -> float:
    """The steepest slope (degrees) along the character's eased path on `terrain` (world heights), over
    SLOPE_WINDOW_CM of path (world cm)."""
    step = max(1, int(round(SLOPE_WINDOW_CM / p.spec.scale / p.path.spacing)))
    xz = p.path.xz[::step] * p.spec.scale
    if len(xz) < 2:
        return 0.0
    h = np.asarray(terrain.heights(xz), np.float64)
    run = np.maximum(np.linalg.norm(np.diff(xz, axis=0), axis=1), 1e-6)
    return float(np.degrees(np.arctan(np.abs(np.diff(h)) / run)).max())


def frame_tolerance(p: Prepared, flat_ground: bool, off_path: np.ndarray | None = None, steepest: float = 0.0) -> int:
    """How far (output frames) the result's frame count may be from the estimate, by what the measurements
    found harder to predict: arrival frames, uneven ground, jumps, facing off the path."""
    kinds = ["flat"]
    off = np.zeros(p.plan.frames) if off_path is None else off_path
    backward = walks_backward(p, off)
    if backward.any():
        # the backward speed is the walk's; other gaits walked backwards are not measured but once (a 4 m
        # crouch: 55 frames over the walk's model)
        other = (p.plan.gait[:, gaits.WALK] < 0.5) & backward
        kinds.append("away" if other.any() else "backward")
    if ((off > SIDEWAYS_RAD) & (off <= AWAY_RAD)).any():
        kinds.append("sideways")
    if ((off > AWAY_RAD) & ~backward).any():
        kinds.append("away")
    if any(s.arrival_frame_60 is not None for s in p.segments):
        kinds.append("arrival")
    if not flat_ground:
        kinds.append("steep" if steepest > STEEP_DEG else "terrain")
    if any(s.gait == "jump" for s in p.segments):
        kinds.append("jump")
    worst = max(TOLERANCE_60[k] for k in kinds)
    return max(2, int(np.ceil(worst * p.spec.output_fps / layout.INTERNAL_FPS)))


def estimate_character(p: Prepared, flat_ground: bool = True, terrain=None) -> CharacterEstimate:
    """One prepared character's estimate (its plan, no frame loop); `flat_ground`: the terrain is flat;
    `terrain` (world heights), when not flat, for its slopes along the path."""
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
    off_path = facing_off_path(p)
    frames = output_frames(estimated_frames_60(p, off_path), fps)
    steepest = 0.0 if flat_ground or terrain is None else steepest_deg(p, terrain)
    return CharacterEstimate(p.spec.id, fps, frames, frame_tolerance(p, flat_ground, off_path, steepest), out)
