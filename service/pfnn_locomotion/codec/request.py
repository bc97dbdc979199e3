"""Request validation: every bad input is rejected before any work, with the field named and the fix said.

Turns a `pb.AnimateRequest` into plain per-character specs (numpy arrays, world space, the character's
own scale). Nothing here knows about gRPC.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..engine import gaits
from ..engine.errors import RequestError
from ..engine.geometry.path import polyline_length
from ..engine.skeleton import N_JOINTS

MODE_NAMES = {0: "constant", 1: "constant", 2: "linear", 3: "cubic"}
OUTPUT_FPS = (24, 25, 30, 50, 60)


@dataclasses.dataclass(frozen=True)
class Limits:
    max_characters: int = 256
    max_frames: int = 36_000  # per character at 60 fps (10 minutes)
    max_path_points: int = 200_000
    max_mesh_triangles: int = 2_000_000
    max_mesh_vertices: int = 6_000_000  # 3 x max_mesh_triangles: an unshared triangle list
    max_message_bytes: int = 256 * 1024 * 1024
    max_concurrent_jobs: int = 4
    max_cached_terrains: int = 16
    max_character_frames: int = 2_000_000  # per request, bounds memory


@dataclasses.dataclass
class SegmentSpec:
    gait: str
    start_cm: float
    end_cm: float
    speed_scale: float
    stand_seconds: float
    arrival_frame: int  # output frames, 0 = none
    index: int


@dataclasses.dataclass
class CharacterSpec:
    index: int
    id: str
    path_xz: np.ndarray  # [N,2] world cm, consecutive duplicates removed
    segments: list
    mode: str
    output_fps: int
    foot_ik: bool
    corner_radius_cm: float  # 0 = automatic
    settle_seconds: float
    scale: float
    pose: np.ndarray | None  # [31,3] world cm
    previous_pose: np.ndarray | None


MAX_COORD_CM = 1e7  # 100 km: anything farther out is a unit mistake, not a scene


def _finite(values: np.ndarray, field: str):
    bad = ~np.isfinite(values) | (np.abs(values) > MAX_COORD_CM)
    if bad.any():
        i = int(np.argmax(bad))
        raise RequestError(field, f"value {i} is {values[i]}: every number must be finite and within "
                                  f"+-{MAX_COORD_CM:.0e} cm (check the scene's units)")


def _pose(values, field: str) -> np.ndarray | None:
    if len(values) == 0:
        return None
    if len(values) != N_JOINTS * 3:
        raise RequestError(field, f"needs {N_JOINTS * 3} numbers ([31,3] joint world positions) or none, "
                                  f"got {len(values)}")
    arr = np.asarray(values, np.float64)
    _finite(arr, field)
    return arr.reshape(N_JOINTS, 3)


def validate_character(ch, index: int, limits: Limits) -> CharacterSpec:
    f = f"characters[{index}]"
    pts = np.asarray(ch.path_xz_cm, np.float64)
    if len(pts) % 2:
        raise RequestError(f"{f}.path_xz_cm", f"needs pairs of numbers (x, z), got {len(pts)} values")
    if len(pts) // 2 > limits.max_path_points:
        raise RequestError(f"{f}.path_xz_cm", f"has {len(pts) // 2} points, the limit is {limits.max_path_points}; "
                                              "resample the curve more coarsely")
    _finite(pts, f"{f}.path_xz_cm")
    pts = pts.reshape(-1, 2)
    if len(pts):
        keep = np.r_[True, np.linalg.norm(np.diff(pts, axis=0), axis=-1) > 1e-6]
        pts = pts[keep]
    if len(pts) < 2:
        raise RequestError(f"{f}.path_xz_cm", f"needs at least 2 distinct points, got {len(pts)}")
    length = float(polyline_length(pts)[-1])
    if length < 1.0:
        raise RequestError(f"{f}.path_xz_cm", f"is {length:.3f} cm long; a path must be at least 1 cm long")
    opts = ch.options
    fastest = max(gaits.NATURAL_SPEED.values()) * gaits.USER_SPEED_SCALE_RANGE[1] * (float(ch.scale) or 1.0)
    if length / fastest > limits.max_frames:
        raise RequestError(f"{f}.path_xz_cm", f"is {length:.0f} cm long: at least {length / fastest:.0f} frames at "
                                              f"60 fps, the limit is {limits.max_frames}; shorten or split the path")
    if opts.mode not in MODE_NAMES:
        raise RequestError(f"{f}.options.mode", f"unknown value {opts.mode}; use PHASE_MODE_CONSTANT, "
                                                "PHASE_MODE_LINEAR or PHASE_MODE_CUBIC")
    fps = opts.output_fps or 60
    if fps not in OUTPUT_FPS:
        raise RequestError(f"{f}.options.output_fps", f"must be one of {OUTPUT_FPS} (or 0 for 60), got {fps}")
    radius = float(opts.corner_radius_cm)
    if not np.isfinite(radius) or not 0 <= radius <= 500:
        raise RequestError(f"{f}.options.corner_radius_cm", f"must be between 0 (automatic) and 500, got {radius}")
    settle = float(opts.settle_seconds)
    if not np.isfinite(settle) or not 0 <= settle <= 30:
        raise RequestError(f"{f}.options.settle_seconds", f"must be between 0 (1 s) and 30, got {settle}")
    scale = float(ch.scale) or 1.0
    if not np.isfinite(scale) or not 0.2 <= scale <= 5.0:
        raise RequestError(f"{f}.scale", f"must be between 0.2 and 5 (character hip height / 100 cm), got {scale}")
    segs = []
    prev_end = 0.0
    tol = 1.0
    lo, hi = gaits.USER_SPEED_SCALE_RANGE
    for j, sg in enumerate(ch.segments):
        sf = f"{f}.segments[{j}]"
        name = gaits.proto_to_name(sg.gait)
        if name is None:
            raise RequestError(f"{sf}.gait", f"unknown or unspecified gait {sg.gait}; use GAIT_STAND, GAIT_WALK, "
                                             "GAIT_JOG, GAIT_CROUCH or GAIT_JUMP")
        start, end = float(sg.start_cm), float(sg.end_cm)
        for k, v in (("start_cm", start), ("end_cm", end), ("speed_scale", sg.speed_scale),
                     ("stand_seconds", sg.stand_seconds)):
            if not np.isfinite(v):
                raise RequestError(f"{sf}.{k}", f"must be finite, got {v}")
        if start < -tol or end > length + tol:
            raise RequestError(sf, f"[{start:.1f}, {end:.1f}] cm is outside the path, which is {length:.1f} cm long")
        if end < start or (end == start and name != "stand"):
            raise RequestError(f"{sf}.end_cm", f"must be greater than start_cm ({start:.1f}); only GAIT_STAND "
                                               "segments may have zero length")
        if start < prev_end - tol:
            raise RequestError(f"{sf}.start_cm", f"{start:.1f} overlaps the previous segment, which ends at "
                                                 f"{prev_end:.1f}; segments must be sorted and must not overlap")
        scale_k = float(sg.speed_scale) or 1.0
        if not lo <= scale_k <= hi:
            raise RequestError(f"{sf}.speed_scale", f"must be between {lo} and {hi} (or 0 for 1.0), got {scale_k}")
        stand_s = float(sg.stand_seconds)
        if name == "stand":
            stand_s = stand_s or 2.0
            if not 0 < stand_s <= 600:
                raise RequestError(f"{sf}.stand_seconds", f"must be between 0 (2 s) and 600, got {stand_s}")
        elif stand_s:
            raise RequestError(f"{sf}.stand_seconds", "applies to GAIT_STAND segments only")
        if sg.arrival_frame < 0:
            raise RequestError(f"{sf}.arrival_frame", f"must be >= 0 (0 = no constraint), got {sg.arrival_frame}")
        segs.append(SegmentSpec(name, max(start, 0.0), min(end, length), scale_k, stand_s, int(sg.arrival_frame), j))
        prev_end = end
    pose = _pose(ch.joint_positions_cm, f"{f}.joint_positions_cm")
    prev = _pose(ch.previous_joint_positions_cm, f"{f}.previous_joint_positions_cm")
    if prev is not None and pose is None:
        raise RequestError(f"{f}.previous_joint_positions_cm", "needs joint_positions_cm as well")
    return CharacterSpec(
        index=index, id=ch.id or f"character-{index}", path_xz=pts, segments=segs,
        mode=MODE_NAMES[opts.mode], output_fps=fps,
        foot_ik=opts.foot_ik if opts.HasField("foot_ik") else True,
        corner_radius_cm=radius, settle_seconds=settle or 1.0, scale=scale, pose=pose, previous_pose=prev)


def validate_request(request, limits: Limits | None = None) -> list[CharacterSpec]:
    """All characters of a request as specs; raises RequestError naming the first bad field."""
    limits = limits or Limits()
    n = len(request.characters)
    if n == 0:
        raise RequestError("characters", "is empty; send at least one character")
    if n > limits.max_characters:
        raise RequestError("characters", f"has {n} characters, the limit is {limits.max_characters} per request; "
                                         "split the request")
    specs = [validate_character(ch, i, limits) for i, ch in enumerate(request.characters)]
    seen = {}
    for sp in specs:
        if sp.id in seen:
            raise RequestError(f"characters[{sp.index}].id", f"{sp.id!r} is already used by characters[{seen[sp.id]}]; "
                                                             "ids must be unique")
        seen[sp.id] = sp.index
    return specs
