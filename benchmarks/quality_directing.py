"""The directing columns of the quality table (issue 15): what a request asked (facings, stands, turns in place,
an end facing, a start pose, jumps), measured on the returned motion with `engine/metrics_directing.py`.

What was asked is read from the validated request and the returned root positions alone: the distance along the
drawn path is the root's nearest point on it (`metrics.distance_along_path`), never the engine's plan. Facing
errors leave out `BLEND_MARGIN_FRAMES` around each change of the asked facing (the engine shows a change over 20
frames; the network follows a few frames behind) and the turns in place, which have their own columns.
"""

from __future__ import annotations

import numpy as np

from pfnn_locomotion.engine import metrics
from pfnn_locomotion.engine import metrics_directing as md
from pfnn_locomotion.engine.geometry.path import polyline_length, resample
from pfnn_locomotion.engine.prepare import facing_from_pose
from pfnn_locomotion.engine.skeleton import default_skeleton

BLEND_MARGIN_FRAMES = 20  # frames left out of the facing error on each side of a change of the asked facing
TANGENT_HALF_CM = 20.0  # the drawn path's direction at a point: the chord over +-this (cm x scale)
ARRIVE_TOL_CM = 3.0  # a stand or the path end is reached within this (cm x scale; the engine's arrival is 3 cm)
STAND_SETTLE_FRAMES = 20  # a stand is judged from this many frames after it is reached (the gait's 20-frame ramp)
STAND_LEAVE_FRAMES = 10  # ...to this many frames before it is planned to end (the ramp out starts 10 before)
SETOFF_CM = 5.0  # a turn in place has ended when the returned path distance passes this (cm x scale)
END_SETTLE_FRAMES = 30  # an end facing is judged on the last frames: the turn has ended, the settle stands
JUMP_APPROACH_CM = (300.0, 100.0)  # the running height is the hips' median this far before a jump (cm x scale)
POSE_BONE_TOL_CM = 0.5  # a given pose has the skeleton's bone lengths within this (cm x scale)
JUMP_MARGIN_CM = 100.0  # a jump's peak and airborne frames are looked for within this of its segment (cm x scale)


def _tangents(path_xz: np.ndarray, along: np.ndarray, scale: float) -> np.ndarray:
    """Unit directions `[F,2]` of the drawn path at distances `along [F]` (a chord, so corners are smoothed)."""
    pts, s = resample(np.asarray(path_xz, np.float64), 1.0 * scale)
    h = TANGENT_HALF_CM * scale
    a = np.stack([np.interp(along - h, s, pts[:, k]) for k in (0, 1)], -1)
    b = np.stack([np.interp(along + h, s, pts[:, k]) for k in (0, 1)], -1)
    d = b - a
    return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)


def _yaw(d: np.ndarray) -> np.ndarray:
    return np.arctan2(d[..., 0], d[..., 1])


def _first(mask: np.ndarray) -> int | None:
    hit = np.flatnonzero(mask)
    return int(hit[0]) if hit.size else None


def _segment_at(spec, d: float):
    """The moving segment at drawn distance `d` (the one arriving there at a boundary); None in a gap."""
    for sg in spec.segments:
        if sg.gait != "stand" and sg.start_cm < d <= sg.end_cm + 1e-6:
            return sg
    for sg in spec.segments:
        if sg.gait != "stand" and sg.start_cm - 1e-6 <= d <= sg.end_cm:
            return sg
    return None


def _asked_facing(spec, root_xz, along, tangent):
    """Yaw asked per frame `[F]` and its facing key per frame (a change of key is a blend)."""
    F = len(along)
    yaw, keys = np.empty(F), []
    for f in range(F):
        sg = _segment_at(spec, along[f])
        kind = "path" if sg is None else sg.facing
        if kind == "fixed":
            yaw[f] = sg.facing_yaw_rad
        elif kind == "target":
            toward = np.asarray(sg.facing_target_cm) - root_xz[f]
            yaw[f] = _yaw(toward)
        elif kind == "backward":
            yaw[f] = _yaw(-tangent[f])
        else:
            yaw[f] = _yaw(tangent[f])
        keys.append((kind, None if sg is None else (sg.facing_yaw_rad, sg.facing_target_cm)))
    return yaw, keys


def _bone_lengths(pose: np.ndarray) -> np.ndarray:
    parents = default_skeleton().parents
    return np.array([np.linalg.norm(pose[j] - pose[parents[j]]) for j in range(1, len(pose))])


def _longest_run(mask: np.ndarray) -> int:
    edges = np.flatnonzero(np.diff(np.r_[0, np.asarray(mask, np.int8), 0]))
    return int((edges[1::2] - edges[::2]).max()) if edges.size else 0


def _directed(spec) -> bool:
    return (
        spec.end_yaw_rad is not None or spec.end_target_cm is not None or any(s.facing != "path" for s in spec.segments)
    )


def _end_yaw(spec, root_xz) -> float | None:
    if spec.end_yaw_rad is not None:
        return float(spec.end_yaw_rad)
    if spec.end_target_cm is not None:
        return float(_yaw(np.asarray(spec.end_target_cm) - root_xz))
    return None


def directing_metrics(spec, a: dict, terrain) -> dict:
    """The directing columns of one engine character: its validated `spec`, its result as `result_arrays`
    (`a`), the request's terrain (world cm)."""
    sc = spec.scale
    root, yaw, joints, prog = a["root"][:, [0, 2]], a["yaw"], a["joints"], a["progress"]
    F = len(yaw)
    path = spec.path_xz_cm
    length = float(polyline_length(path)[-1])
    along = metrics.distance_along_path(root, path, scale=sc)
    tangent = _tangents(path, along, sc)
    arrived = _first(along >= length - ARRIVE_TOL_CM * sc)
    end_yaw = _end_yaw(spec, root[-1])
    out: dict = {"scale": sc}
    # Facing: outside the blends, the turns in place, the stands' arrivals at the path end.
    fe = None
    if _directed(spec):
        asked, keys = _asked_facing(spec, root, along, tangent)
        mask = np.ones(F, bool)
        for f in range(1, F):
            if keys[f] != keys[f - 1]:
                mask[max(f - BLEND_MARGIN_FRAMES, 0) : f + BLEND_MARGIN_FRAMES] = False
        if arrived is not None and end_yaw is not None:
            mask[arrived:] = False
            mask[F - END_SETTLE_FRAMES :] = True
            asked[F - END_SETTLE_FRAMES :] = end_yaw
        fe = md.facing_error_deg(yaw, asked, mask)
    out["facing_error_deg_mean"] = None if fe is None else fe["mean"]
    out["facing_error_deg_max"] = None if fe is None else fe["max"]
    # Stands: each stand segment once reached, and the settle at the path end (unless it turns there).
    windows = []
    for sg in spec.segments:
        if sg.gait == "stand" and sg.stand_seconds > 0:
            f0 = _first(along >= sg.start_cm - ARRIVE_TOL_CM * sc)
            if f0 is None:
                continue
            leave = _first((along > sg.start_cm + ARRIVE_TOL_CM * sc) & (np.arange(F) > f0))
            stop = f0 + int(round(sg.stand_seconds * 60)) - STAND_LEAVE_FRAMES
            windows.append(slice(f0 + STAND_SETTLE_FRAMES, min(stop, F if leave is None else leave)))
    if arrived is not None and end_yaw is None:
        windows.append(slice(arrived + STAND_SETTLE_FRAMES, F))
    still = [md.stand_stillness(root, joints, w) for w in windows if w.stop - w.start >= 10]
    out["stand_root_drift_cm"] = max((s["root_drift_cm"] for s in still), default=None)
    out["stand_foot_motion_cm"] = max((s["foot_motion_cm"] for s in still), default=None)
    out["overshoot_cm"] = md.overshoot_cm(root, path, along >= length - JUMP_MARGIN_CM * sc)
    # Turns in place: at the start (a pose facing away from the path) and after arriving (an end facing).
    strays, errors = [], []
    # (A pose away from the path start walks a lead-in first: its turn is not on the spot and is not judged.)
    if spec.pose_cm is not None and np.linalg.norm(path[0] - spec.pose_cm[0, [0, 2]]) <= 5 * sc:
        want = _yaw(path[1] - path[0])
        if md.angle_deg(facing_from_pose(spec.pose_cm) - want) > spec.turn_in_place_deg:
            setoff = _first(prog > SETOFF_CM * sc)
            if setoff is not None:
                strays.append(float(np.linalg.norm(root[:setoff] - root[0], axis=-1).max()))
                errors.append(float(md.angle_deg(yaw[setoff] - want)))
    if end_yaw is not None and arrived is not None:
        strays.append(float(np.linalg.norm(root[arrived:] - path[-1], axis=-1).max()))
        errors.append(float(md.angle_deg(yaw[-1] - end_yaw)))
    out["turn_in_place_path_cm"] = max(strays, default=None)
    out["turn_in_place_facing_error_deg"] = max(errors, default=None)
    out["start_pose_error_cm"] = (
        None if spec.pose_cm is None else float(np.linalg.norm(joints[0] - spec.pose_cm, axis=-1).max())
    )
    # The exact start is promised for poses with the skeleton's bone lengths (others match bone directions).
    out["start_pose_bones_match"] = spec.pose_cm is not None and bool(
        np.abs(_bone_lengths(spec.pose_cm) - _bone_lengths(joints[0])).max() <= POSE_BONE_TOL_CM * sc
    )
    out["shin_gap_cm_min"] = float(md.shin_gap_cm(joints).min())
    # Jumps: the hips' rise over their running height and the frames with both feet off the ground.
    rises, air = [], []
    hips = md.hips_height(joints, terrain.heights)
    off = md.airborne(joints, terrain.heights, sc)
    for sg in spec.segments:
        if sg.gait != "jump":
            continue
        run_up = (along >= sg.start_cm - JUMP_APPROACH_CM[0] * sc) & (along <= sg.start_cm - JUMP_APPROACH_CM[1] * sc)
        near = (along >= sg.start_cm - JUMP_MARGIN_CM * sc) & (along <= sg.end_cm + JUMP_MARGIN_CM * sc)
        if run_up.any() and near.any():
            rises.append(float(hips[near].max() - np.median(hips[run_up])))
            air.append(_longest_run(off & near))  # the jump's flight, not a jog's short flights around it
    out["jump_rise_cm"] = min(rises, default=None)
    out["airborne_frames"] = min(air, default=None)
    return out


DIRECTING_KEYS = (
    "facing_error_deg_mean",
    "facing_error_deg_max",
    "stand_root_drift_cm",
    "stand_foot_motion_cm",
    "overshoot_cm",
    "turn_in_place_path_cm",
    "turn_in_place_facing_error_deg",
    "start_pose_error_cm",
    "shin_gap_cm_min",
    "jump_rise_cm",
    "airborne_frames",
)
MIN_KEYS = {"shin_gap_cm_min", "jump_rise_cm", "airborne_frames"}  # a scene's worst character is its smallest


def _on(check):
    """A target of issue 15: judged with foot IK on only."""
    return lambda r: check(r) if r["ik"] else None


def _opt(v, check):
    return None if v is None else bool(check(v))


# (column, what it asks, check of a row -> True / False / None when it does not apply); lengths x the row's scale.
_DIRECTING = [
    (
        "facing",
        "facing error mean <= 5 and max <= 15 deg",
        lambda r: (
            None
            if r.get("facing_error_deg_mean") is None
            else r["facing_error_deg_mean"] <= 5.0 and r["facing_error_deg_max"] <= 15.0
        ),
    ),
    (
        "stand",
        "stands: root drift <= 1 cm and foot motion <= 1 cm (one re-plant per foot allowed), x scale",
        lambda r: (
            None
            if r.get("stand_root_drift_cm") is None
            else max(r["stand_root_drift_cm"], r["stand_foot_motion_cm"]) <= 1.0 * r["scale"]
        ),
    ),
    ("overshoot", "overshoot <= 3 cm x scale", lambda r: _opt(r.get("overshoot_cm"), lambda v: v <= 3.0 * r["scale"])),
    (
        "turn",
        "turn in place: stray <= 20 cm x scale, final facing error <= 10 deg",
        lambda r: (
            None
            if r.get("turn_in_place_path_cm") is None
            else r["turn_in_place_path_cm"] <= 20.0 * r["scale"] and r["turn_in_place_facing_error_deg"] <= 10.0
        ),
    ),
    ("shins", "shin gap >= 4 cm x scale", lambda r: _opt(r.get("shin_gap_cm_min"), lambda v: v >= 4.0 * r["scale"])),
    (
        "pose",
        "start pose error <= 1 cm x scale (poses with the skeleton's bone lengths)",
        lambda r: _opt(
            r.get("start_pose_error_cm") if r.get("start_pose_bones_match") else None, lambda v: v <= r["scale"]
        ),
    ),
    (
        "jump",
        "jump: hips rise >= 15 cm x scale and >= 8 airborne frames",
        lambda r: (
            None
            if r.get("jump_rise_cm") is None
            else r["jump_rise_cm"] >= 15.0 * r["scale"] and r["airborne_frames"] >= 8
        ),
    ),
]


DIRECTING_TARGETS = [(key, text, _on(check)) for key, text, check in _DIRECTING]


def directing_detail(r: dict, key: str) -> str:
    """What a failing directing target measured."""
    f = lambda k, d=1: "-" if r.get(k) is None else f"{r[k]:.{d}f}"  # noqa: E731
    return {
        "facing": f"mean {f('facing_error_deg_mean')}, max {f('facing_error_deg_max')} deg (5, 15)",
        "stand": f"root {f('stand_root_drift_cm', 2)}, foot {f('stand_foot_motion_cm', 2)} cm ({r['scale']:.1f})",
        "overshoot": f"{f('overshoot_cm', 2)} cm ({3 * r['scale']:.1f})",
        "turn": f"stray {f('turn_in_place_path_cm')} cm, facing {f('turn_in_place_facing_error_deg')} deg (20, 10)",
        "shins": f"{f('shin_gap_cm_min', 2)} cm ({4 * r['scale']:.1f})",
        "pose": f"{f('start_pose_error_cm', 2)} cm ({r['scale']:.1f})",
        "jump": f"rise {f('jump_rise_cm')} cm, {r.get('airborne_frames')} airborne frames (15, 8)",
    }[key]
