"""A quality report per character (issue 16): how well the result did what was asked, from the metrics of
`metrics.py` (the same functions, on the same arrays, as `benchmarks/quality.py`), plus a one-line verdict.

Scale-aware: penetration is measured against the clearances times the character's scale (the feet of a
character at scale s sit s times as high), so a small or large character is judged as the network's own.
Everything is in world cm and output frames.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import layout, metrics
from .facing import BLEND_FRAMES
from .geometry.path import polyline_length
from .prepare import LEAD_IN_MIN_CM
from .specs import CharacterMotion, CharacterSpec, Terrain

# The verdict's goals: shared/docs/quality.md's targets (skate, penetration with IK on), the arrival within
# one frame, the facing within issue 15's 5 deg mean / 15 deg max, and the path within 10 cm (x scale).
SKATE_HEEL_CM, SKATE_TOE_CM = 0.25, 0.15
PENETRATION_CM = 0.05
PATH_DEV_MAX_CM = 10.0
ARRIVAL_FRAMES = 1.0
FACING_MEAN_DEG, FACING_MAX_DEG = 5.0, 15.0


@dataclasses.dataclass
class ArrivalError:
    segment: int  # index in the request
    wanted_frame: int  # the request's arrival_frame (output frames)
    reached_frame: float  # when the root crossed the segment end (fractional output frame; -1: never)
    error_frames: float


@dataclasses.dataclass
class QualityReport:
    """One character's numbers (world cm, output frames, degrees) and a verdict for people."""

    path_deviation_mean_cm: float
    path_deviation_max_cm: float
    skate_heel_cm: float  # mean horizontal slide per output frame of a heel in contact
    skate_toe_cm: float
    penetration_max_cm: float  # deepest heel/toe below terrain + clearance x scale
    arrivals: list[ArrivalError]
    facing_error_mean_deg: float | None  # None: no segment asked for a facing
    facing_error_max_deg: float | None
    warnings: list[str]
    verdict: str
    yield_delay_seconds: float | None = None  # avoidance ran: the most it is behind its unavoided plan


def _penetration(joints: np.ndarray, terrain: Terrain, scale: float) -> float:
    """`metrics.penetration` at network size (joints and heights / scale), back in world cm."""

    def heights(xz: np.ndarray) -> np.ndarray:
        return terrain.heights(xz * scale) / scale

    return metrics.penetration(joints / scale, heights)["max_cm"] * scale


# With an end facing, the segments' facing is judged until the root is this close to the path end (cm x scale,
# the engine's arrival), and the end facing on the last half second (the settle after the turn).
END_ARRIVE_CM, END_JUDGE_SECONDS = 3.0, 0.5


def _facing_error(spec: CharacterSpec, motion: CharacterMotion, root_xz: np.ndarray) -> tuple[float, float] | None:
    """Mean and max (deg) of the root's facing against what the segments asked, on frames inside a segment
    with a facing and farther than `BLEND_FRAMES` (at 60 fps) from its start and end; with an end facing, up to
    the arrival at the path end, plus the end facing on the last frames (the turn on the spot is not judged: it
    was counted against the segment's facing, 9-12 deg mean walking past a target and turning 180 deg)."""
    asked = [s for s in spec.segments if s.facing != "path" and s.gait != "stand"]
    if not asked:
        return None
    prog = np.asarray(motion.path_distance_cm, np.float64)
    yaw = np.asarray(motion.root_yaw_rad, np.float64)
    path = spec.path_xz_cm
    s_path = polyline_length(path)
    margin = BLEND_FRAMES * motion.fps / 60.0
    frames = np.arange(len(prog))
    errors = []
    ends = spec.end_yaw_rad is not None or spec.end_target_cm is not None
    if ends:  # an end facing turns on the spot after arriving: those frames are the turn's, the last ones its result
        arrived = np.flatnonzero(prog >= s_path[-1] - END_ARRIVE_CM * spec.scale)
        if arrived.size:
            prog = np.where(frames > arrived[0], np.inf, prog)
        last = frames[-int(END_JUDGE_SECONDS * motion.fps) :]
        if spec.end_yaw_rad is not None:
            want_end = np.full(len(last), spec.end_yaw_rad)
        else:
            d = np.asarray(spec.end_target_cm) - root_xz[last]
            want_end = np.arctan2(d[:, 0], d[:, 1])
        errors.append(np.degrees(np.abs(np.angle(np.exp(1j * (yaw[last] - want_end))))))
    for seg in asked:
        inside = np.flatnonzero((prog >= seg.start_cm) & (prog <= seg.end_cm))
        if not inside.size:
            continue
        keep = inside[(frames[inside] >= inside[0] + margin) & (frames[inside] <= inside[-1] - margin)]
        if not keep.size:
            continue
        if seg.facing == "fixed":
            want = np.full(len(keep), seg.facing_yaw_rad)
        elif seg.facing == "target" and seg.facing_target_cm is not None:
            d = np.asarray(seg.facing_target_cm) - root_xz[keep]
            want = np.arctan2(d[:, 0], d[:, 1])
        else:  # backward: against the path's direction where the character is
            i = np.clip(np.searchsorted(s_path, prog[keep]), 1, len(path) - 1)
            d = path[i] - path[i - 1]
            want = np.arctan2(d[:, 0], d[:, 1]) + np.pi
        errors.append(np.degrees(np.abs(np.angle(np.exp(1j * (yaw[keep] - want))))))
    if not errors:
        return None
    e = np.concatenate(errors)
    return float(e.mean()), float(e.max())


def _verdict(r: QualityReport, scale: float, foot_ik: bool) -> str:
    problems = []
    if r.path_deviation_max_cm > PATH_DEV_MAX_CM * scale:
        problems.append(f"strays {r.path_deviation_max_cm:.0f} cm from the path")
    if r.skate_heel_cm > SKATE_HEEL_CM * scale or r.skate_toe_cm > SKATE_TOE_CM * scale:
        problems.append("feet slide")
    if foot_ik and r.penetration_max_cm > PENETRATION_CM * scale:
        problems.append(f"a foot sinks {r.penetration_max_cm:.1f} cm into the ground")
    late = [a for a in r.arrivals if a.error_frames > ARRIVAL_FRAMES]
    if late:
        problems.append(f"{len(late)} arrival(s) off by up to {max(a.error_frames for a in late):.1f} frames")
    if r.facing_error_max_deg is not None and (
        r.facing_error_mean_deg > FACING_MEAN_DEG or r.facing_error_max_deg > FACING_MAX_DEG  # type: ignore[operator]
    ):
        problems.append(f"facing off by up to {r.facing_error_max_deg:.0f} deg")
    if r.warnings:
        problems.append(f"{len(r.warnings)} warning(s)")
    return "Good: on the path, feet planted" if not problems else "Check: " + "; ".join(problems)


def quality_report(spec: CharacterSpec, motion: CharacterMotion, terrain: Terrain) -> QualityReport:
    """The report of one character's result (`motion`, world units) for what `spec` asked, on `terrain`."""
    # The feet's metrics read only the foot joints, which are among the legs' (the first 11 of 31): the rest
    # is not converted.
    joints = np.asarray(motion.joint_positions_cm[:, : layout.LEG_JOINTS_END], np.float64)
    root_xz = np.asarray(motion.root_position_cm, np.float64)[:, [0, 2]]
    contacts = np.asarray(motion.contacts, np.float64)
    skate = metrics.foot_skate(joints, contacts)
    # A character posed away from the path walks to its start first: that walk is part of what it follows.
    followed = spec.path_xz_cm
    if spec.pose_cm is not None and np.linalg.norm(spec.pose_cm[0, [0, 2]] - spec.path_xz_cm[0]) > LEAD_IN_MIN_CM:
        followed = np.vstack([spec.pose_cm[0, [0, 2]], spec.path_xz_cm])
    dev = metrics.path_deviation(root_xz, followed)
    arrivals = []
    constrained = [s for s in spec.segments if s.arrival_frame]
    if constrained:
        along = metrics.distance_along_path(root_xz, spec.path_xz_cm)
        for s in constrained:
            got = metrics.crossing_frame(along, s.end_cm)
            reached = -1.0 if got is None else got
            err = float(len(along)) if got is None else abs(got - s.arrival_frame)
            arrivals.append(ArrivalError(s.index, s.arrival_frame, reached, err))
    facing = _facing_error(spec, motion, root_xz)
    report = QualityReport(
        path_deviation_mean_cm=dev["mean_cm"],
        path_deviation_max_cm=dev["max_cm"],
        skate_heel_cm=skate["heel"],
        skate_toe_cm=skate["toe"],
        penetration_max_cm=_penetration(joints, terrain, spec.scale),
        arrivals=arrivals,
        facing_error_mean_deg=None if facing is None else facing[0],
        facing_error_max_deg=None if facing is None else facing[1],
        warnings=list(motion.warnings),
        verdict="",
    )
    report.verdict = _verdict(report, spec.scale, spec.foot_ik)
    return report
