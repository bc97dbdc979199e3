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

from . import gaits, layout
from .errors import RequestError
from .facing import ALONG_PATH, Directing, FacingPlan, Spec, facing_plan
from .geometry.path import EasedPath

# Every plan begins standing this long (a fifth of a second) before it moves; chosen, not measured (the
# history the network sees is standing already: the controller starts it standing for a full window).
START_STAND_FRAMES = 12
# Below this planned speed (cm/frame: starting and stopping) the future trajectory is shown as planned:
# the measured response curves (gaits.RESPONSE) begin at 0.6. Chosen, not measured.
MIN_COMPENSATED_SPEED = 0.3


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


def _speed_profile(path: EasedPath, segments: list[Segment], scale_per_segment: np.ndarray):
    """Target speed and gait name per distance-grid sample, plus the indices where the character stops."""
    s = path.s
    speed = np.full(len(s), gaits.NATURAL_SPEED["walk"])
    gait_idx = np.full(len(s), 1)  # walk in gaps
    stops: list[tuple[int, int]] = []  # (grid index, stand frames)
    for k, seg in enumerate(segments):
        if seg.gait == "stand":
            stops.append((_stop_index(s, seg.start_cm), seg.stand_frames))
            continue
        m = (s >= seg.start_cm) & (s < seg.end_cm)
        speed[m] = gaits.NATURAL_SPEED[seg.gait] * seg.speed_scale * scale_per_segment[k]
        gait_idx[m] = gaits.NAMES.index(seg.gait)
    return speed, gait_idx, stops


def _limit_acceleration(speed: np.ndarray, ds: np.ndarray, stop_idx: list[int], accel: float) -> np.ndarray:
    """Speeds `[M]` along the distance grid that start and end at 0 (and at each stop) and change by at
    most `accel` cm/frame^2. In squared speed the limit is additive, `u_i <= u_{i-1} + 2 a ds`, so each pass
    is a running minimum: `u_i = C_i + min_{j<=i} (T_j - C_j)` with `C` the cumulative `2 a ds`."""
    target = speed.astype(np.float64) ** 2
    target[0] = target[-1] = 0.0
    target[np.minimum(np.asarray(stop_idx, np.int64), len(target) - 1)] = 0.0
    c = np.concatenate([[0.0], np.cumsum(2.0 * accel * ds)])
    u = np.minimum.accumulate(target - c) + c  # forward: accelerate from each stop
    rc = c[-1] - c  # distance-cost to the end, for the backward pass
    u = np.minimum(u, (np.minimum.accumulate((u - rc)[::-1]) + rc[::-1])[::-1])  # backward: brake
    return np.sqrt(np.maximum(u, 0.0))


def _timeline(path, segments, scales, settle_frames, directing: Directing | None = None):
    """The plan's key times: `(times, dists, gait names, facing specs, facing spans, grid times)`; entry
    `k` holds from `times[k]` (frames) at distance `dists[k]` in gait `names[k]` facing `specs[k]`. Stands
    (segments, the settle at the end) and turns in place are entries of zero motion; `grid times` are the
    times the character passes each path sample (for arrival frames)."""
    d = directing or Directing(specs=tuple(ALONG_PATH for _ in segments))
    speed, gait_idx, stops = _speed_profile(path, segments, scales)
    ds = np.diff(path.s)
    v = _limit_acceleration(speed, ds, [i for i, _ in stops], gaits.ACCELERATION)
    dt = 2.0 * ds / np.maximum(v[1:] + v[:-1], 1e-6)
    t = START_STAND_FRAMES + d.turn_start_frames + np.concatenate([[0.0], np.cumsum(dt)])
    # Pauses: every grid time after a stop is pushed back by its stand time.
    for i, frames in stops:
        t[i + 1 :] += frames
    face = np.full(len(path.s), -1)  # facing segment per grid sample (-1: a gap, along the path)
    for k, seg in enumerate(segments):
        if seg.gait != "stand":
            face[(path.s >= seg.start_cm) & (path.s < seg.end_cm)] = k
    table = np.empty(len(segments) + 1, object)  # each segment's facing spec, looked up per sample in bulk
    for k, seg in enumerate(segments):
        table[k] = d.specs[k] if seg.gait != "stand" else ALONG_PATH
    table[-1] = ALONG_PATH  # face -1: a gap
    spec_of = table[face].tolist()
    times: list[float] = []
    dists: list[float] = []
    names: list[int] = []
    specs: list[Spec] = []

    def add(time: float, dist: float, gait: int, spec: Spec) -> None:
        times.append(float(time))
        dists.append(float(dist))
        names.append(int(gait))
        specs.append(spec)

    add(0.0, 0.0, gaits.STAND, d.start)  # stand before starting
    spans: dict[int, tuple[float, float]] = {}
    if d.turn_start_frames:
        add(START_STAND_FRAMES, 0.0, gaits.WALK, d.start)  # turn on the spot in walking steps
        spans[len(times)] = (float(START_STAND_FRAMES), float(START_STAND_FRAMES + d.turn_start_blend))
    pause_after = dict(stops)
    base = len(times)  # one entry per grid sample (in bulk), then each pause's two entries in its place
    times += t.tolist()
    dists += path.s.astype(np.float64).tolist()
    names += np.asarray(gait_idx).astype(int).tolist()
    specs += spec_of
    for i in sorted(pause_after, reverse=True):  # stand still here, facing as it arrived, then go on
        k = base + i
        times[k : k + 1] = [float(t[i]), float(t[i] + 1e-6 + pause_after[i])]
        dists[k : k + 1] = [float(path.s[i])] * 2
        names[k : k + 1] = [int(gaits.STAND), int(gait_idx[i])]
        specs[k : k + 1] = [spec_of[i - 1] if i else spec_of[0], spec_of[i]]
    names[-1] = gaits.STAND  # arrived: stand (the settle)
    specs[-1] = specs[-2] if len(specs) > 1 else specs[-1]  # the end sample is in no segment
    if d.end is not None and d.turn_end_frames:
        names[-1] = gaits.WALK  # turn on the spot in walking steps
        add(t[-1] + d.turn_end_frames, path.s[-1], gaits.STAND, d.end)
        spans[len(times) - 1] = (float(t[-1]), float(t[-1] + d.turn_end_blend))
    add(times[-1] + settle_frames, path.s[-1], gaits.STAND, specs[-1])
    return np.array(times), np.array(dists), np.array(names), specs, spans, t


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
    # Gait per frame: the gait of the interval each frame falls in, then a linear transition.
    which = np.clip(np.searchsorted(times, frame_t, side="right") - 1, 0, len(names) - 1)
    onehot = np.stack([gaits.WEIGHTS[g] for g in gaits.NAMES])[names[which]]  # one row per frame
    w = gaits.TRANSITION_FRAMES
    pad = np.concatenate([np.repeat(onehot[:1], w, 0), onehot, np.repeat(onehot[-1:], w, 0)])
    cum = np.cumsum(np.vstack([np.zeros((1, layout.N_GAITS)), pad]), 0)
    smooth = (cum[w:] - cum[:-w]) / w  # box of w frames, centred (half before, half after)
    gait = smooth[w // 2 : w // 2 + T]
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
