"""The metrics and targets of the quality table (`benchmarks/quality.py`, which documents them): one row per engine
run (`evaluate`) or mocap clip (`mocap_row`), and `TARGETS`, the checks of a row."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "service"))

from pfnn_locomotion.codec.request import decode_terrain, validate_request
from pfnn_locomotion.engine import metrics
from pfnn_locomotion.engine import metrics_directing as md
from pfnn_locomotion.engine import skeleton as sk_mod
from pfnn_locomotion.engine.geometry.path import polyline_length
from pfnn_locomotion.engine.geometry.terrain import FlatTerrain
from pfnn_locomotion.engine.prepare import LEAD_IN_MIN_CM, auto_corner_radius, facing_from_pose
from pfnn_locomotion.io.bvh import read_bvh
from pfnn_locomotion.io.preview import render_preview
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import result_arrays
from quality_directing import DIRECTING_KEYS, DIRECTING_TARGETS, MIN_KEYS, directing_metrics

MOCAP_CLIPS = {"LocomotionFlat04_000": 2332, "LocomotionFlat09_000": None, "NewCaptures10_000": None}  # 120 fps cut
STEADY_MARGIN = 45  # frames left out around gait changes, starts and stops when measuring cadence and speed
RAISED_CM, RAISED_MARGIN = 20.0, 60
SHARP_TURN_DEG = 20.0  # a path vertex turning more than this is a corner: deviation bounded by the easing radius
SMOOTH_DEV_MAX_CM = 10.0
STAND_AT_CM = 3.0  # frames this close to a stand pause (cm along the path; the engine arrives within 3) stand

# quality.md's reference and goals.
MOCAP_CADENCE = {"walk": (1.8, 2.1), "jog": (2.6, 2.7), "run": (3.2, 3.2)}
MOCAP_FLOAT = {"heel": (8.0, 11.0), "toe": (3.0, 4.4)}


def _foot_metrics(skate: dict, pen: dict, flt: dict) -> dict:
    """The row fields of the feet: skate, penetration and float (metrics.py's dicts)."""
    return {
        "foot_skate_cm": skate["heel"],
        "foot_skate_toe_cm": skate["toe"],
        "penetration_cm": pen["max_cm"],
        "penetration_share": pen["frames_share"],
        "float_cm": flt["heel"],
        "float_toe_cm": flt["toe"],
    }


def _within(v, lo, hi):
    return v is not None and lo <= v <= hi


def _s(row) -> float:
    """The row's character scale: every centimetre target is for the network's size, times this."""
    return row.get("scale") or 1.0


def _cadence_ok(row):
    judged = [
        _within(row["cadence_steps_per_s"].get(g), 0.8 * lo, 1.2 * hi)
        for g, (lo, hi) in MOCAP_CADENCE.items()
        if g in row["cadence_steps_per_s"]
    ]
    return all(judged) if judged else None


# (column, what it asks, check of a row -> True / False / None when it does not apply). Lengths are for the
# network's size, times the row's scale (quality.md); the directing targets of issue 15 follow.
TARGETS = [
    ("skate_heel", "heel skate <= 0.25 cm/frame", lambda r: r["foot_skate_cm"] <= 0.25 * _s(r)),
    ("skate_toe", "toe skate <= 0.15 cm/frame", lambda r: r["foot_skate_toe_cm"] <= 0.15 * _s(r)),
    (
        "penetr",
        "no penetration with IK on (<= 0.05 cm)",
        lambda r: r["penetration_cm"] <= 0.05 * _s(r) if r["ik"] else None,
    ),
    (
        "float",
        "float within 1 cm of mocap (heel 7-12, toe 2-5.4 cm)",
        lambda r: (
            _within(r["float_cm"], (MOCAP_FLOAT["heel"][0] - 1) * _s(r), (MOCAP_FLOAT["heel"][1] + 1) * _s(r))
            and _within(r["float_toe_cm"], (MOCAP_FLOAT["toe"][0] - 1) * _s(r), (MOCAP_FLOAT["toe"][1] + 1) * _s(r))
        ),
    ),
    (
        "path_dev",
        "path deviation: smooth paths mean < 3 cm and max < 10 cm; paths with corners max < easing radius",
        lambda r: (
            r["path_dev_max_cm"] < r["path_dev_max_target_cm"]
            and (r["path_corners"] or r["path_dev_mean_cm"] < 3.0 * _s(r))
        ),
    ),
    ("yaw", "facing change <= 6 deg/frame", lambda r: r["max_yaw_step_deg"] <= 6.0),
    (
        "trans",
        "transition ratio < 1.5",
        lambda r: None if r["transition_ratio"] is None else r["transition_ratio"] < 1.5,
    ),
    ("cadence", "walk/jog cadence within 20% of mocap", _cadence_ok),
    ("bones", "bone length change < 0.1%", lambda r: r["bone_length_change"] < 1e-3),
    ("start", "start offset < 5 cm", lambda r: r["start_offset_cm"] < 5.0 * _s(r)),
    (
        "arrival",
        "arrival frames met within 1 frame",
        lambda r: None if r["arrival_error_frames"] is None else r["arrival_error_frames"] <= 1.0,
    ),
    *DIRECTING_TARGETS,
]

from crowd_metrics import CROWD_TARGETS, crowd_fields, planned_paths  # noqa: E402  (issue 18: crowd rows, avoidance)

TARGETS += CROWD_TARGETS

# ---- engine metrics


def _sharp_corners(path_xz) -> bool:
    d = np.diff(path_xz, axis=0)
    ang = np.arctan2(d[:, 0], d[:, 1])
    turn = np.degrees(np.abs(np.angle(np.exp(1j * np.diff(ang)))))
    return bool((turn > SHARP_TURN_DEG).any())


def _steady_masks(progress, pieces, events, F, margin=STEADY_MARGIN, scale=1.0, yields=()) -> dict:
    """Gait name -> frames `[F]` inside a moving piece of that gait and `margin` frames away from every event
    (and from avoidance's yield stretches, `(from_cm, to_cm)` along the path)."""
    away = np.ones(F, bool)
    for f in events:
        away[max(f - margin, 0) : f + margin] = False
    for lo, hi in yields:
        inside = np.flatnonzero((progress >= lo - STAND_AT_CM * scale) & (progress <= hi + STAND_AT_CM * scale))
        if len(inside):
            away[max(int(inside[0]) - margin, 0) : int(inside[-1]) + margin] = False
    masks: dict[str, np.ndarray] = {}
    for gait, a, _ in pieces:
        if gait == "stand":
            away &= np.abs(progress - a) > STAND_AT_CM * scale  # standing at a pause is no gait's steady motion
    for gait, a, b in pieces:
        if gait == "stand":
            continue
        m = (progress >= a) & (progress < b) & away
        masks[gait] = masks.get(gait, np.zeros(F, bool)) | m
    return masks


def _gait_stats(root_xz, contacts, masks, fps) -> tuple[dict, dict]:
    cadence, speed = {}, {}
    for gait, m in masks.items():
        st = metrics.cadence_and_speed(root_xz, contacts, m, fps)
        if st is not None:
            cadence[gait], speed[gait] = st["cadence_steps_per_s"], st["speed_mps"]
    return cadence, speed


def character_metrics(spec, res: pb.CharacterResult, terrain, parents, planned=None, yields=()) -> dict:
    """Every metric of quality.md for one engine character (its validated spec and result). `planned [N,2]`:
    the path avoidance planned it along when that is not the drawn one (a sideways give within the request's
    `avoid_corridor_cm`, `crowd_metrics.planned_paths`): deviation is measured from it, and the give itself is
    `path_give_cm_max`. `yields`: stretches `(from_cm, to_cm)` along the path where avoidance slows or stops it:
    like stand pauses, they are no gait's steady motion (cadence and speed leave them out)."""
    a = result_arrays(res)
    joints, contacts, progress, fps = a["joints"], a["contacts"], a["progress"], res.fps
    F = res.frame_count
    sc = spec.scale
    skate = metrics.foot_skate(joints, contacts)
    pen = metrics.penetration(joints, terrain.heights, sc)
    flt = metrics.float_height(joints, contacts, terrain.heights)
    # A character posed away from the path walks to its start first (the engine's lead-in): that walk is
    # part of the path it is asked to follow.
    followed = spec.path_xz_cm
    if spec.pose_cm is not None and np.linalg.norm(spec.pose_cm[0, [0, 2]] - spec.path_xz_cm[0]) > LEAD_IN_MIN_CM:
        followed = np.vstack([spec.pose_cm[0, [0, 2]], spec.path_xz_cm])
    give = None
    if planned is not None:
        give = metrics.path_deviation(planned, followed)["max_cm"]
        followed = planned
    dev = metrics.path_deviation(a["root"][:, [0, 2]], followed)
    length = float(polyline_length(spec.path_xz_cm)[-1])
    segs = [(s.gait, s.start_cm, s.end_cm) for s in spec.segments] or [("walk", 0.0, length)]
    changes = metrics.gait_change_frames(progress, segs, length, sc)
    moving = np.flatnonzero(progress > metrics.STAND_TOL_CM * sc)
    ends = np.flatnonzero(progress >= length - metrics.STAND_TOL_CM * sc)
    events = changes + ([int(moving[0])] if moving.size else []) + ([int(ends[0])] if ends.size else [])
    cadence, speed = _gait_stats(
        a["root"][:, [0, 2]],
        contacts,
        _steady_masks(progress, metrics.gait_pieces(segs, length, sc), events, F, scale=sc, yields=yields),
        fps,
    )
    if spec.pose_cm is not None:
        start = float(np.linalg.norm(joints[0, 0, [0, 2]] - spec.pose_cm[0, [0, 2]]))
    else:
        start = float(np.linalg.norm(a["root"][0, [0, 2]] - spec.path_xz_cm[0]))
    along = (
        metrics.distance_along_path(a["root"][:, [0, 2]], spec.path_xz_cm, scale=sc)
        if any(s.arrival_frame for s in spec.segments)
        else None
    )
    crossings = [(metrics.crossing_frame(along, s.end_cm), s.arrival_frame) for s in spec.segments if s.arrival_frame]
    errors = [float(F) if got is None else abs(got - want) for got, want in crossings]
    radius = spec.corner_radius_cm or auto_corner_radius(spec)
    corners = _sharp_corners(followed)
    return {
        **_foot_metrics(skate, pen, flt),
        "path_dev_mean_cm": dev["mean_cm"],
        "path_dev_max_cm": dev["max_cm"],
        "path_give_cm_max": give,
        "path_corners": corners,
        "path_dev_max_target_cm": radius if corners else SMOOTH_DEV_MAX_CM * sc,
        "max_yaw_step_deg": metrics.max_yaw_step_deg(a["yaw"]),
        "transition_ratio": metrics.transition_ratio(joints, changes) if changes else None,
        "gait_change_frames": changes,
        "speed_mps": speed,
        "cadence_steps_per_s": cadence,
        "arrival_error_frames": max(errors) if errors else None,
        "bone_length_change": metrics.bone_length_change(joints, parents, sc),
        "fk_mismatch_cm": metrics.fk_mismatch_cm(joints, a["rot"], a["offsets"]),
        "start_offset_cm": start,
        "frames": F,
        **directing_metrics(spec, a, terrain),
    }


MEAN_KEYS = {"float_cm", "float_toe_cm", "speed_mps", "cadence_steps_per_s", "frames"}


def aggregate(rows: list[dict]) -> dict:
    """One scene row from its characters: the worst character, the mean for float, cadence, speed, frames."""
    out = {}
    for key in rows[0]:
        vals = [r[key] for r in rows]
        if key == "gait_change_frames":
            out[key] = vals[0]
        elif isinstance(vals[0], dict):
            gaits_seen = sorted({g for v in vals for g in v})
            out[key] = {g: float(np.mean([v[g] for v in vals if g in v])) for g in gaits_seen}
        elif any(v is None for v in vals):
            kept = [v for v in vals if v is not None]
            out[key] = (min(kept) if key in MIN_KEYS else max(kept)) if kept else None
        elif key in MIN_KEYS:
            out[key] = min(vals)
        elif key in MEAN_KEYS:
            out[key] = float(np.mean(vals))
        else:
            out[key] = max(vals)
    return out


def evaluate(name: str, request: pb.AnimateRequest, response: pb.AnimateResponse, ik, avoided=None) -> dict:
    """The table row of one engine run: metrics per character, aggregated, and the target checks. `avoided`:
    the run's `AnimateResult.avoided` (else avoidance's plans are made again, without the animated check)."""
    specs = validate_request(request)
    terrain = decode_terrain(request.terrain if request.HasField("terrain") else None)
    parents = sk_mod.default_skeleton().parents
    paths, yields = planned_paths(request, avoided)
    per = [
        character_metrics(s, r, terrain, parents, g, y) for s, r, g, y in zip(specs, response.characters, paths, yields)
    ]
    row = {"name": name, "source": "engine", "ik": ik, "characters": len(per), **aggregate(per)}
    row.update(crowd_fields(request, response))
    row["checks"] = {key: check(row) for key, _, check in TARGETS}
    return row


# ---- mocap


def read_gait_keys(path) -> list[tuple[int, str]]:
    """`*_gait.txt`: (1-based frame at 120 fps, gait name) keyframes; the gait blends linearly between them."""
    keys = []
    for line in Path(path).read_text().split("\n"):
        if line.strip():
            f, g = line.split()[:2]
            keys.append((int(f), g))
    return keys


def mocap_gaits(keys, F: int, step: int = 2):
    """Change frames (middle of each blend between different gaits) and steady masks per gait, at 120/step fps."""
    to60 = lambda f: (f - 1) / step  # noqa: E731
    changes: list[int] = []
    masks: dict[str, np.ndarray] = {}
    bounds = keys + [(F * step + 1, keys[-1][1])]
    for (f0, g0), (f1, g1) in zip(bounds[:-1], bounds[1:]):
        a, b = int(np.ceil(to60(f0))), int(min(np.floor(to60(f1)), F))
        if g0 == g1:
            if g0 != "stand":
                m = masks.setdefault(g0, np.zeros(F, bool))
                m[a:b] = True
        else:
            changes.append(int(round(to60(0.5 * (f0 + f1)))))
    return [c for c in changes if c < F], masks


def mocap_result(joints, contacts) -> pb.CharacterResult:
    """Mocap arrays as a result message, for `render_preview`."""
    F = len(joints)
    root = joints[:, 0] * np.array([1.0, 0.0, 1.0])
    return pb.CharacterResult(
        id="mocap",
        fps=60,
        frame_count=F,
        root_position_cm=root.reshape(-1).tolist(),
        joint_positions_cm=joints.reshape(-1).tolist(),
        contacts=contacts.astype(np.float32).reshape(-1).tolist(),
    )


def mocap_row(data_root: Path, clip: str, cut, out_dir) -> dict:
    names, parents, offsets, fps, root, rot = read_bvh(data_root / "animations" / f"{clip}.bvh")
    step = fps // 60
    fk_joints = metrics.mocap_positions(names, parents, offsets, root[:cut:step], rot[:cut:step])
    joints = metrics.despike(fk_joints)
    F = len(joints)
    contacts = metrics.mocap_contacts(joints)
    floor = FlatTerrain(0.0)
    feet_y = joints[:, list(sk_mod.FOOT_JOINTS), 1]
    up = ((feet_y > RAISED_CM) & contacts).any(1).astype(float)
    raised = np.convolve(up, np.ones(2 * RAISED_MARGIN + 1), "same") > 0
    ground = ~raised
    skate = metrics.foot_skate(joints, contacts)
    pen = metrics.penetration(joints[ground], floor.heights)
    flt = metrics.float_height(joints, contacts & ground[:, None], floor.heights)
    changes, masks = mocap_gaits(read_gait_keys(data_root / "animations" / f"{clip}_gait.txt"), F, step)
    cadence, speed = _gait_stats(joints[:, 0, [0, 2]], contacts, {g: m & ground for g, m in masks.items()}, 60)
    yaw = np.array([facing_from_pose(p) for p in joints])
    # The clip's own footstep annotation (touchdowns at 120 fps, up to its last one): a check on the contacts.
    touchdowns = np.array([int(v) for v in (data_root / "animations" / f"{clip}_footsteps.txt").read_text().split()])
    annotated = np.arange(F) <= (touchdowns.max() - 1) // step
    on_step = np.zeros(F, bool)
    on_step[np.minimum((touchdowns - 1) // step, F - 1)] = True
    footsteps = {
        g: float(on_step[m & ground & annotated].sum() / (m & ground & annotated).sum() * 60)
        for g, m in masks.items()
        if (m & ground & annotated).sum() >= 60
    }
    row = {
        "name": clip,
        "source": "mocap",
        "ik": None,
        "characters": 1,
        **_foot_metrics(skate, pen, flt),
        "path_dev_mean_cm": None,
        "path_dev_max_cm": None,
        "path_give_cm_max": None,
        "path_corners": None,
        "path_dev_max_target_cm": None,
        "max_yaw_step_deg": metrics.max_yaw_step_deg(yaw),
        "transition_ratio": metrics.transition_ratio(joints, changes) if changes else None,
        "gait_change_frames": changes,
        "speed_mps": speed,
        "cadence_steps_per_s": cadence,
        "arrival_error_frames": None,
        "bone_length_change": metrics.bone_length_change(fk_joints, sk_mod.default_skeleton().parents),
        "fk_mismatch_cm": None,
        "start_offset_cm": None,
        "frames": F,
        "raised_foot_frames": int(raised.sum()),
        "cadence_footsteps_steps_per_s": footsteps,
        "scale": 1.0,
        **dict.fromkeys(DIRECTING_KEYS),
        "shin_gap_cm_min": float(md.shin_gap_cm(joints[ground]).min()),  # the human reference
        "checks": {key: None for key, _, _ in TARGETS},
    }
    if out_dir is not None:
        render_preview(
            [mocap_result(joints, contacts)],
            [],
            floor.heights,
            out_dir / f"mocap_{clip}.png",
            title=f"mocap {clip} (60 fps)",
        )
    return row
