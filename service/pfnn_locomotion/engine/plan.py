"""A character's plan: where along the (eased) path it should be, and in which gait, at every frame.

Built once per character before the frame loop. Speeds come from the gait segments (the gait's natural
speed x its speed scale); starts and stops respect an acceleration limit (a forward and a backward pass
over the distance grid); a stand segment is a pause at its start; gait weights change linearly over
`TRANSITION_FRAMES`. Arrival frames scale the cruise speed of the stretch before them.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from . import gaits, layout, plan_kernels
from .errors import RequestError
from .facing import ALONG_PATH, Directing, FacingPlan, facing_plan
from .geometry.path import EasedPath

# Every plan begins standing this long (a fifth of a second) before it moves; chosen, not measured (the
# history the network sees is standing already: the controller starts it standing for a full window).
START_STAND_FRAMES = 12
# Below this planned speed (cm/frame: starting and stopping) the future trajectory is shown as planned:
# the measured response curves (gaits.RESPONSE) begin at 0.6. Chosen, not measured.
MIN_COMPENSATED_SPEED = 0.3


GAIT_ROWS = np.stack([gaits.WEIGHTS[g] for g in gaits.NAMES])  # [5, N_GAITS]: each gait's input weights, by index


@dataclasses.dataclass
class Segment:
    """One gait segment along the eased path (distances in cm at network scale, frames at 60 fps)."""

    gait: str
    start_cm: float  # along the eased path
    end_cm: float
    speed_scale: float = 1.0
    stand_frames: int = 0
    arrival_frame_60: float | None = None  # plan frame at which end_cm must be reached
    index: int = -1  # position in the request, for error messages


@dataclasses.dataclass(frozen=True)
class Plan:
    """Per plan frame (60 fps): where along the eased path a character should be and its gait weights."""

    distance_cm: np.ndarray  # [T] target distance along the eased path per frame
    gait: np.ndarray  # [T,6] gait input weights per frame
    frames: int  # T
    arrival_frames: dict  # segment index -> plan frame of its end
    facing: FacingPlan | None = None  # None: along the path on every frame
    # Per plan frame, the path sample of the stop in force (a stand pause until it ends, then the path end):
    # the frame loop keeps the root from passing it (controller.OVERSHOOT_CM). None: the path end throughout.
    stop_idx: np.ndarray | None = None

    @functools.cached_property
    def show_gain(self) -> np.ndarray:
        """[T] trajectory speed shown to the network / planned speed (see gaits.shown_speed): made when the
        frame loop first asks (avoidance builds many trial plans of which it keeps few)."""
        return _show_gain(self.distance_cm, self.gait)


def _stop_index(s: np.ndarray, d: float) -> int:
    """The distance-grid sample `s [M]` (cm) nearest to a stop at `d` (cm). (The first sample at or past it,
    as before, stood 2 cm late: a 2 cm grid's 300 cm is 300.0001.)"""
    half = 0.5 * (s[1] - s[0]) if len(s) > 1 else 0.0
    return min(int(np.searchsorted(s, d - half)), len(s) - 1)


def _grid(path: EasedPath, segments: list[Segment], scale_per_segment: np.ndarray, base: int):
    """Per distance-grid sample: the time it is passed (frames from `base`, pauses included), the gait index
    and the facing segment (-1: a gap); and the stops `(grid index, stand frames)`. Target speeds come from the
    gait segments (walk in gaps), starting and ending at 0 and at each stop, squared speed changing by at most
    2 x `gaits.ACCELERATION` x the step (`plan_kernels.limit_acceleration`); compiled, `plan_kernels.grid`."""
    s = path.s
    moving = [(k, seg) for k, seg in enumerate(segments) if seg.gait != "stand"]
    stops = [(_stop_index(s, seg.start_cm), seg.stand_frames) for seg in segments if seg.gait == "stand"]
    t, gait_idx, face = plan_kernels.grid(
        np.asarray(s, np.float64),
        np.array([seg.start_cm for _, seg in moving], np.float64),
        np.array([seg.end_cm for _, seg in moving], np.float64),
        np.array(
            [gaits.NATURAL_SPEED[seg.gait] * seg.speed_scale * scale_per_segment[k] for k, seg in moving], np.float64
        ),
        np.array([gaits.NAMES.index(seg.gait) for _, seg in moving], np.int64),
        np.array([k for k, _ in moving], np.int64),
        gaits.NATURAL_SPEED["walk"],
        np.array([i for i, _ in stops], np.int64),
        np.array([f for _, f in stops], np.float64),
        float(base),
        2.0 * gaits.ACCELERATION,
    )
    return t, gait_idx, face, stops


def _timeline(path, segments, scales, settle_frames, directing: Directing | None = None):
    """The plan's key times: `(times, dists, gait names, facing specs, facing spans, grid times)`; entry
    `k` holds from `times[k]` (frames) at distance `dists[k]` in gait `names[k]` facing `specs[k]`. Stands
    (segments, the settle at the end) and turns in place are entries of zero motion; `grid times` are the
    times the character passes each path sample (for arrival frames)."""
    d = directing or Directing(specs=tuple(ALONG_PATH for _ in segments))
    # grid times (every one after a stop pushed back by its stand time), gaits, facing segment per sample
    t, gait_idx, face, stops = _grid(path, segments, scales, START_STAND_FRAMES + d.turn_start_frames)
    table = np.empty(len(segments) + 1, object)  # each segment's facing spec, looked up per sample in bulk
    for k, seg in enumerate(segments):
        table[k] = d.specs[k] if seg.gait != "stand" else ALONG_PATH
    table[-1] = ALONG_PATH  # face -1: a gap
    spec_of = table[face].tolist()
    spans: dict[int, tuple[float, float]] = {}
    head_t, head_n, specs = [0.0], [gaits.STAND], [d.start]  # stand before starting
    if d.turn_start_frames:  # turn on the spot in walking steps
        head_t.append(float(START_STAND_FRAMES))
        head_n.append(gaits.WALK)
        specs.append(d.start)
        spans[len(head_t)] = (float(START_STAND_FRAMES), float(START_STAND_FRAMES + d.turn_start_blend))
    # One entry per grid sample; a pause's sample is two: stand still here, facing as it arrived, then go on.
    pause_after = dict(stops)
    at = np.array(sorted(pause_after), np.int64)
    grid_t, grid_d, grid_n = t, np.asarray(path.s, np.float64), np.asarray(gait_idx, np.int64)
    if len(at):  # (np.insert costs about 15 us a call)
        frames = np.array([pause_after[i] for i in at.tolist()], np.float64)
        grid_t = np.insert(grid_t, at + 1, t[at] + 1e-6 + frames)
        grid_d = np.insert(grid_d, at + 1, grid_d[at])
        grid_n = np.insert(grid_n, at + 1, grid_n[at])
        grid_n[at + np.arange(len(at))] = gaits.STAND
    grid_s = list(spec_of)
    for i in reversed(at.tolist()):
        grid_s[i : i + 1] = [spec_of[i - 1] if i else spec_of[0], spec_of[i]]
    specs += grid_s
    last = len(head_t) + len(grid_t) - 1  # the path end's entry
    end = d.end if d.turn_end_frames else None  # a turn on the spot after arriving
    tail_t = [] if end is None else [float(t[-1] + d.turn_end_frames)]
    tail_t.append((tail_t[-1] if tail_t else float(grid_t[-1])) + settle_frames)  # the settle
    times = np.concatenate([head_t, grid_t, tail_t])
    dists = np.concatenate([np.zeros(len(head_t)), grid_d, np.full(len(tail_t), float(path.s[-1]))])
    names = np.concatenate([np.array(head_n, np.int64), grid_n, np.full(len(tail_t), gaits.STAND, np.int64)])
    names[last] = gaits.STAND if end is None else gaits.WALK  # arrived: stand, or turn on the spot in walking steps
    specs[-1] = specs[-2]  # the end sample is in no segment
    if end is not None:
        specs.append(end)
        spans[last + 1] = (float(t[-1]), float(t[-1] + d.turn_end_blend))
    specs.append(specs[-1])
    return times, dists, names, specs, spans, t


def solve_speed_scales(
    path: EasedPath,
    segments: list[Segment],
    settle_frames: int,
    field: str,
    output_fps: int = layout.INTERNAL_FPS,
    directing: Directing | None = None,
    ranges: dict | None = None,
) -> np.ndarray:
    """Per segment, the multiple of its speed that meets the arrival frames (1 where none binds): the cruise
    speed of each stretch before a constrained end, by bisection. `ranges`, when given, gets for every moving
    segment index `(earliest, latest)` plan frames at which its end can be reached (earlier constraints met).
    Raises RequestError, naming `field`, for an arrival frame outside its range (in output frames)."""
    fps = layout.INTERNAL_FPS
    scales = np.ones(len(segments))
    lo, hi = gaits.SPEED_SCALE_RANGE
    prev_end_idx = -1
    for k, seg in enumerate(segments):
        if seg.arrival_frame_60 is None and (ranges is None or seg.gait == "stand"):
            continue
        if seg.gait == "stand":
            raise RequestError(
                f"{field}.segments[{seg.index}].arrival_frame",
                "applies to moving segments; put it on the segment before the stand",
            )
        span = slice(prev_end_idx + 1, k + 1)
        movers = [j for j in range(span.start, span.stop) if segments[j].gait != "stand"]

        def arrival(c, movers=movers, seg=seg):
            trial = scales.copy()
            trial[movers] = c
            grid_t = _timeline(path, segments, trial, settle_frames, directing)[-1]
            return float(np.interp(seg.end_cm, path.s, grid_t))

        t_lo, t_hi = arrival(hi), arrival(lo)  # faster arrives earlier
        if ranges is not None:
            ranges[seg.index] = (t_lo, t_hi)
        target = seg.arrival_frame_60
        if target is None:
            continue
        if not (t_lo - 0.5 <= target <= t_hi + 0.5):
            raise RequestError(
                f"{field}.segments[{seg.index}].arrival_frame",
                f"cannot be met within the gaits' natural speed range: the end of this segment can be reached "
                f"between frames {t_lo * output_fps / fps:.0f} and {t_hi * output_fps / fps:.0f} "
                f"(at {output_fps} fps), "
                f"asked {target * output_fps / fps:.0f}; move the frame or change the gait",
            )
        a, b = lo, hi
        for _ in range(30):  # bisection: arrival time decreases with speed
            mid = 0.5 * (a + b)
            if arrival(mid) > target:
                a = mid
            else:
                b = mid
            if b - a < 1e-4:
                break
        scales[movers] = 0.5 * (a + b)
        prev_end_idx = k
    return scales


class PlanTooLong(RequestError):
    """A plan longer than the frames it may have (`build_plan`'s `max_frames`), found before it is made."""


def build_plan(
    path: EasedPath,
    segments: list[Segment],
    settle_frames: int,
    field: str,
    output_fps: int = layout.INTERNAL_FPS,
    directing: Directing | None = None,
    max_frames: int | None = None,
) -> Plan:
    """The per-frame plan of one character along `path` (its segments' distances on the eased path, cm),
    ending with `settle_frames` of standing; raises RequestError, naming `field`, when an arrival frame
    cannot be met (the message counts in output frames at `output_fps`, as the request does), and
    PlanTooLong when it would take more than `max_frames` frames (checked before any per-frame array is
    made: a few stops stacked centimetres apart once asked for 4 million frames, 1.4 GB)."""
    scales = solve_speed_scales(path, segments, settle_frames, field, output_fps, directing)
    times, dists, names, specs, spans, grid_t = _timeline(path, segments, scales, settle_frames, directing)
    T = int(np.ceil(times[-1])) + 1
    if max_frames is not None and max_frames < T:
        raise PlanTooLong(
            f"{field}.path_xz_cm",
            f"needs about {T} frames at {layout.INTERNAL_FPS} fps, the limit is {max_frames}; "
            "shorten the path or split it",
        )
    frame_t = np.arange(T, dtype=np.float64)
    distance = np.interp(frame_t, times, dists)
    # Gait per frame: the gait of the interval each frame falls in, then a linear transition (a centred box of
    # TRANSITION_FRAMES frames; compiled, `plan_kernels.gait_weights`).
    gait = np.empty((T, layout.N_GAITS))
    at = np.searchsorted(times, frame_t, side="right")
    plan_kernels.gait_weights(at, names, GAIT_ROWS, gaits.TRANSITION_FRAMES, gait)
    arrivals = {
        seg.index: float(np.interp(seg.end_cm, path.s, grid_t)) for seg in segments if seg.arrival_frame_60 is not None
    }
    stop_idx = np.full(T, len(path.s) - 1, np.int64)
    pauses = sorted(
        (_stop_index(path.s, seg.start_cm), seg.stand_frames)
        for seg in segments
        if seg.gait == "stand" and seg.stand_frames > 0
    )
    for i, frames in reversed(pauses):  # the earliest pause not yet over wins
        stop_idx[frame_t <= grid_t[i] + frames] = i
    return Plan(
        distance_cm=distance,
        gait=gait,
        frames=T,
        arrival_frames=arrivals,
        facing=None if directing is None or directing.default else facing_plan(T, times, specs, spans),
        stop_idx=stop_idx if pauses else None,
    )


def _show_gain(distance: np.ndarray, gait: np.ndarray) -> np.ndarray:
    """Per frame, how much faster than planned the future trajectory must be shown so that the network's
    root really moves at the planned speed (the moving gaits' response curves, blended by gait weight)."""
    speed = np.gradient(distance) if len(distance) > 1 else np.zeros(len(distance))
    w = gait[:, [gaits.WALK, gaits.JOG, gaits.CROUCH]]
    jog_like = np.where(gait[:, gaits.JUMP] > 0.5, gaits.shown_speed("jump", speed), gaits.shown_speed("jog", speed))
    shown = (
        w[:, 0] * gaits.shown_speed("walk", speed) + w[:, 1] * jog_like + w[:, 2] * gaits.shown_speed("crouch", speed)
    )
    total = w.sum(1)
    gain = np.where((total > 1e-6) & (speed > MIN_COMPENSATED_SPEED), shown / np.maximum(total * speed, 1e-9), 1.0)
    k = gaits.TRANSITION_FRAMES  # smoothed like the gaits, so the shown speed never jumps
    pad = np.pad(gain, (k // 2, k - k // 2 - 1), mode="edge")
    return np.convolve(pad, np.ones(k) / k, mode="valid")
