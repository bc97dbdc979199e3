"""Request -> specs: every field checked once, before any work, with the field named and the fix said.

Turns a `pb.AnimateRequest` into the engine's `AnimateSpec` (numpy arrays, world units, the character's
own scale) and a `pb.Terrain` into a height sampler. Nothing here knows about gRPC.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..client import contract
from ..client.contract import FACING_BY_VALUE, GAIT_BY_VALUE, INTERNAL_FPS, MODE_BY_VALUE, OUTPUT_FPS
from ..engine import gaits
from ..engine.errors import RequestError
from ..engine.geometry.path import polyline_length
from ..engine.geometry.terrain import FlatTerrain, HeightfieldTerrain, MeshTerrain
from ..engine.skeleton import N_JOINTS
from ..engine.specs import AnimateSpec, AvoidanceSpec, CharacterSpec, Limits, SegmentSpec, Terrain

MAX_COORD_CM = 1e7  # 100 km: anything farther out is a unit mistake, not a scene
MAX_JUMP_HEIGHT_CM = 100.0  # at network size; the training data's obstacles are up to about a metre
MAX_YAW_RAD = 1e3  # a yaw is an angle: anything larger is a unit mistake
MAX_AVOID_RADIUS_CM = 500.0  # a body radius past 5 m is a unit mistake
MAX_AVOID_CORRIDOR_CM = 500.0  # a sideways give past 5 m is a new path, not a give
MAX_YIELD_SECONDS = 60.0  # the most avoidance may delay one character


def _point(msg, field: str) -> tuple[float, float]:
    """A `GroundPoint` as world (x, z) cm, both finite."""
    for k in ("x_cm", "z_cm"):
        v = float(getattr(msg, k))
        if not np.isfinite(v) or abs(v) > MAX_COORD_CM:
            raise RequestError(f"{field}.{k}", f"must be finite and within +-{MAX_COORD_CM:.0e} cm, got {v}")
    return float(msg.x_cm), float(msg.z_cm)


def _yaw(v: float, field: str) -> float:
    v = float(v)
    if not np.isfinite(v) or abs(v) > MAX_YAW_RAD:
        raise RequestError(field, f"must be a finite angle in radians (atan2(dir.x, dir.z)), got {v}")
    return v


def _facing(sg, name: str, sf: str) -> dict:
    """A segment's facing fields for `SegmentSpec`, checked."""
    facing = FACING_BY_VALUE.get(int(sg.facing))
    if facing is None:
        raise RequestError(
            f"{sf}.facing",
            f"unknown facing {sg.facing}; use FACING_ALONG_PATH, FACING_FIXED, FACING_BACKWARD or FACING_TARGET",
        )
    out: dict = {"facing": facing}
    if facing == "fixed":
        out["facing_yaw_rad"] = _yaw(sg.facing_yaw_rad, f"{sf}.facing_yaw_rad")
    elif sg.facing_yaw_rad != 0.0:
        raise RequestError(f"{sf}.facing_yaw_rad", "applies to FACING_FIXED only")
    if facing == "target":
        if not sg.HasField("facing_target"):
            raise RequestError(f"{sf}.facing_target", "is required with FACING_TARGET: the point to keep facing")
        out["facing_target_cm"] = _point(sg.facing_target, f"{sf}.facing_target")
    elif sg.HasField("facing_target"):
        raise RequestError(f"{sf}.facing_target", "applies to FACING_TARGET only")
    if name == "stand" and facing != "path":
        raise RequestError(
            f"{sf}.facing",
            "a GAIT_STAND segment keeps the facing it arrives with (a standing character cannot turn); "
            "set the facing on the segment before, or use end_facing at the path end",
        )
    if facing == "backward" and name in ("jog", "jump"):
        raise RequestError(
            f"{sf}.facing",
            f"FACING_BACKWARD with GAIT_{name.upper()}: the network cannot run backwards well "
            "(it reaches about 85% of the speed and stumbles); walk or crouch backwards instead",
        )
    jump_h = float(sg.jump_height_cm)
    if jump_h != 0.0 and name != "jump":
        raise RequestError(f"{sf}.jump_height_cm", "applies to GAIT_JUMP segments only")
    if not np.isfinite(jump_h) or not 0.0 <= jump_h <= MAX_JUMP_HEIGHT_CM:
        raise RequestError(
            f"{sf}.jump_height_cm", f"must be between 0 (40 cm) and {MAX_JUMP_HEIGHT_CM:.0f} (x scale), got {jump_h}"
        )
    out["jump_height_cm"] = jump_h
    return out


def _finite(values: np.ndarray, field: str):
    bad = ~np.isfinite(values) | (np.abs(values) > MAX_COORD_CM)
    if bad.any():
        i = int(np.argmax(bad))
        raise RequestError(
            field,
            f"value {i} is {values[i]}: every number must be finite and within "
            f"+-{MAX_COORD_CM:.0e} cm (check the scene's units)",
        )


def _pose(values, field: str) -> np.ndarray | None:
    if len(values) == 0:
        return None
    if len(values) != N_JOINTS * 3:
        raise RequestError(
            field, f"needs {N_JOINTS * 3} numbers ([31,3] joint world positions) or none, got {len(values)}"
        )
    arr = np.asarray(values, np.float64)
    _finite(arr, field)
    return arr.reshape(N_JOINTS, 3)


def validate_character(ch, index: int, limits: Limits) -> CharacterSpec:
    f = f"characters[{index}]"
    pts = np.asarray(ch.path_xz_cm, np.float64)
    if len(pts) % 2:
        raise RequestError(f"{f}.path_xz_cm", f"needs pairs of numbers (x, z), got {len(pts)} values")
    if len(pts) // 2 > limits.max_path_points:
        raise RequestError(
            f"{f}.path_xz_cm",
            f"has {len(pts) // 2} points, the limit is {limits.max_path_points}; resample the curve more coarsely",
        )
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
        raise RequestError(
            f"{f}.path_xz_cm",
            f"is {length:.0f} cm long: at least {length / fastest:.0f} frames at "
            f"{INTERNAL_FPS} fps, the limit is {limits.max_frames}; shorten or split the path",
        )
    if opts.mode not in MODE_BY_VALUE:
        raise RequestError(
            f"{f}.options.mode",
            f"unknown value {opts.mode}; use PHASE_MODE_CONSTANT, PHASE_MODE_LINEAR or PHASE_MODE_CUBIC",
        )
    fps = opts.output_fps or INTERNAL_FPS
    if fps not in OUTPUT_FPS:
        raise RequestError(
            f"{f}.options.output_fps", f"must be one of {OUTPUT_FPS} (or 0 for {INTERNAL_FPS}), got {fps}"
        )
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
        name = GAIT_BY_VALUE.get(int(sg.gait))
        if name is None:
            raise RequestError(
                f"{sf}.gait",
                f"unknown or unspecified gait {sg.gait}; use GAIT_STAND, GAIT_WALK, GAIT_JOG, GAIT_CROUCH or GAIT_JUMP",
            )
        start, end = float(sg.start_cm), float(sg.end_cm)
        for k, v in (
            ("start_cm", start),
            ("end_cm", end),
            ("speed_scale", sg.speed_scale),
            ("stand_seconds", sg.stand_seconds),
        ):
            if not np.isfinite(v):
                raise RequestError(f"{sf}.{k}", f"must be finite, got {v}")
        if start < -tol or end > length + tol:
            raise RequestError(sf, f"[{start:.1f}, {end:.1f}] cm is outside the path, which is {length:.1f} cm long")
        if end < start or (end == start and name != "stand"):
            raise RequestError(
                f"{sf}.end_cm",
                f"must be greater than start_cm ({start:.1f}); only GAIT_STAND segments may have zero length",
            )
        if start < prev_end - tol:
            raise RequestError(
                f"{sf}.start_cm",
                f"{start:.1f} overlaps the previous segment, which ends at "
                f"{prev_end:.1f}; segments must be sorted and must not overlap",
            )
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
        segs.append(
            SegmentSpec(
                name,
                max(start, 0.0),
                min(end, length),
                scale_k,
                stand_s,
                int(sg.arrival_frame),
                j,
                **_facing(sg, name, sf),
            )
        )
        prev_end = end
    pose = _pose(ch.joint_positions_cm, f"{f}.joint_positions_cm")
    prev = _pose(ch.previous_joint_positions_cm, f"{f}.previous_joint_positions_cm")
    if prev is not None and pose is None:
        raise RequestError(f"{f}.previous_joint_positions_cm", "needs joint_positions_cm as well")
    turn = float(opts.turn_in_place_deg)
    if not np.isfinite(turn) or not 0.0 <= turn <= 180.0:
        raise RequestError(f"{f}.options.turn_in_place_deg", f"must be between 0 (45 deg) and 180 (never), got {turn}")
    end_yaw = end_target = None
    if ch.HasField("end_facing"):
        kind = ch.end_facing.WhichOneof("kind")
        if kind == "yaw_rad":
            end_yaw = _yaw(ch.end_facing.yaw_rad, f"{f}.end_facing.yaw_rad")
        elif kind == "target":
            end_target = _point(ch.end_facing.target, f"{f}.end_facing.target")
        else:
            raise RequestError(f"{f}.end_facing", "is empty; set yaw_rad or target (or leave end_facing out)")
    avoid_r = float(ch.avoid_radius_cm)
    if not np.isfinite(avoid_r) or not 0.0 <= avoid_r <= MAX_AVOID_RADIUS_CM:
        raise RequestError(
            f"{f}.avoid_radius_cm", f"must be between 0 (the request's radius x scale) and {MAX_AVOID_RADIUS_CM:.0f}"
        )
    return CharacterSpec(
        index=index,
        id=ch.id or f"character-{index}",
        path_xz_cm=pts,
        segments=tuple(segs),
        mode=MODE_BY_VALUE[opts.mode],
        output_fps=fps,
        foot_ik=opts.foot_ik if opts.HasField("foot_ik") else True,
        corner_radius_cm=radius,
        settle_seconds=settle or 1.0,
        scale=scale,
        pose_cm=pose,
        previous_pose_cm=prev,
        turn_in_place_deg=turn or 45.0,
        end_yaw_rad=end_yaw,
        end_target_cm=end_target,
        avoid_priority=int(ch.avoid_priority),
        avoid_radius_cm=avoid_r,
    )


def decode_avoidance(request) -> AvoidanceSpec:
    """The request's avoidance options, checked; on by default when it has two or more characters."""
    a = request.avoidance
    enabled = a.enabled if a.HasField("enabled") else len(request.characters) > 1
    radius, corridor, most = float(a.radius_cm), float(a.avoid_corridor_cm), float(a.max_yield_seconds)
    for name, v, hi in (
        ("radius_cm", radius, MAX_AVOID_RADIUS_CM),
        ("avoid_corridor_cm", corridor, MAX_AVOID_CORRIDOR_CM),
        ("max_yield_seconds", most, MAX_YIELD_SECONDS),
    ):
        if not np.isfinite(v) or not 0.0 <= v <= hi:
            raise RequestError(f"avoidance.{name}", f"must be between 0 (the default) and {hi:g}, got {v}")
    return AvoidanceSpec(
        enabled=bool(enabled), radius_cm=radius or 30.0, corridor_cm=corridor, max_yield_seconds=most or 10.0
    )


ROUTE_NAMES = "CONSTANT_ROUTE_AUTO (the default), CONSTANT_ROUTE_BINS or CONSTANT_ROUTE_CONTROL_POINTS"


def decode_constant_route(request) -> str:
    """The request's `constant_route` as a name of `contract.CONSTANT_ROUTES`."""
    if request.constant_route not in contract.CONSTANT_ROUTE_BY_VALUE:
        raise RequestError("constant_route", f"unknown value {request.constant_route}; use {ROUTE_NAMES}")
    return contract.CONSTANT_ROUTE_BY_VALUE[request.constant_route]


def validate_request(request, limits: Limits | None = None) -> list[CharacterSpec]:
    """All characters of a request as specs; raises RequestError naming the first bad field."""
    limits = limits or Limits()
    n = len(request.characters)
    if n == 0:
        raise RequestError("characters", "is empty; send at least one character")
    if n > limits.max_characters:
        raise RequestError(
            "characters", f"has {n} characters, the limit is {limits.max_characters} per request; split the request"
        )
    specs = [validate_character(ch, i, limits) for i, ch in enumerate(request.characters)]
    seen: dict[str, int] = {}  # character id -> its index
    for sp in specs:
        if sp.id in seen:
            raise RequestError(
                f"characters[{sp.index}].id",
                f"{sp.id!r} is already used by characters[{seen[sp.id]}]; ids must be unique",
            )
        seen[sp.id] = sp.index
    return specs


def decode_terrain(
    msg, max_triangles: int | None = None, field: str = "terrain", check: Callable[[], None] | None = None
) -> FlatTerrain | HeightfieldTerrain | MeshTerrain:
    """A height sampler (world cm) from a `pb.Terrain`, every field checked (the error names it). A
    `terrain_id` must have been resolved by the caller before (else NOT_FOUND). `check()` is called in
    bounded steps while a mesh is indexed and may raise to stop."""
    kind = msg.WhichOneof("kind") if msg is not None else None
    if kind is None:
        return FlatTerrain(0.0)
    if kind == "flat":
        h = msg.flat.height_cm
        if not np.isfinite(h):
            raise RequestError(f"{field}.flat.height_cm", f"must be a finite number, got {h}")
        return FlatTerrain(h)
    if kind == "heightfield":
        hf = msg.heightfield
        f = f"{field}.heightfield"
        if hf.rows < 2 or hf.cols < 2:
            raise RequestError(f, f"needs rows >= 2 and cols >= 2, got rows={hf.rows} cols={hf.cols}")
        if not (np.isfinite(hf.cell_size_cm) and hf.cell_size_cm > 0):
            raise RequestError(f"{f}.cell_size_cm", f"must be > 0, got {hf.cell_size_cm}")
        if not (np.isfinite(hf.origin_x_cm) and np.isfinite(hf.origin_z_cm)):
            raise RequestError(f"{f}.origin_x_cm", "origin must be finite")
        n = hf.rows * hf.cols
        if max_triangles is not None and 2 * (hf.rows - 1) * (hf.cols - 1) > max_triangles:
            raise RequestError(f, f"has {2 * (hf.rows - 1) * (hf.cols - 1)} triangles, the limit is {max_triangles}")
        if len(hf.heights_cm) != n:
            raise RequestError(f"{f}.heights_cm", f"needs rows*cols = {n} values, got {len(hf.heights_cm)}")
        heights = np.asarray(hf.heights_cm, np.float64)
        if not np.all(np.isfinite(heights)):
            raise RequestError(f"{f}.heights_cm", f"value {int(np.argmin(np.isfinite(heights)))} is not finite")
        return HeightfieldTerrain(hf.origin_x_cm, hf.origin_z_cm, hf.cell_size_cm, heights.reshape(hf.rows, hf.cols))
    if kind == "mesh":
        m = msg.mesh
        f = f"{field}.mesh"
        if len(m.vertices_cm) == 0 or len(m.indices) == 0:
            raise RequestError(
                f, "is empty: needs vertices_cm [V,3] and indices [T,3]; send no terrain for flat ground"
            )
        if len(m.vertices_cm) % 3:
            raise RequestError(f"{f}.vertices_cm", f"length must be a multiple of 3 (x,y,z), got {len(m.vertices_cm)}")
        if len(m.indices) % 3:
            raise RequestError(
                f"{f}.indices", f"length must be a multiple of 3 (one triangle each), got {len(m.indices)}"
            )
        if max_triangles is not None and len(m.indices) // 3 > max_triangles:
            raise RequestError(f, f"has {len(m.indices) // 3} triangles, the limit is {max_triangles}")
        v = np.asarray(m.vertices_cm, np.float64)
        if not np.all(np.isfinite(v)):
            raise RequestError(f"{f}.vertices_cm", f"value {int(np.argmin(np.isfinite(v)))} is not finite")
        idx = np.asarray(m.indices, np.int64)
        nv = len(v) // 3
        if idx.max() >= nv:
            raise RequestError(f"{f}.indices", f"index {int(idx.max())} is out of range: there are {nv} vertices")
        off = m.off_mesh_height_cm if m.HasField("off_mesh_height_cm") else None
        if off is not None and not np.isfinite(off):
            raise RequestError(f"{f}.off_mesh_height_cm", "must be finite")
        return MeshTerrain(v, idx, off, check=check)
    raise RequestError(
        f"{field}.terrain_id", "was not resolved; upload the terrain with PutTerrain first", code="NOT_FOUND"
    )


def decode_request(
    request,
    limits: Limits,
    terrain_resolver: Callable[[str], Terrain] | None = None,
    characters: list[CharacterSpec] | None = None,
    check: Callable[[], None] | None = None,
) -> AnimateSpec:
    """The engine's job for `request`: validated characters (pass `characters` when already validated)
    and the terrain sampler; a `terrain_id` is looked up with `terrain_resolver(id) -> sampler` (the
    server's cache of uploaded terrains). `check()` may raise to stop a long mesh preparation."""
    specs = characters if characters is not None else validate_request(request, limits)
    route, avoidance = decode_constant_route(request), decode_avoidance(request)
    msg = request.terrain if request.HasField("terrain") else None
    if msg is not None and msg.WhichOneof("kind") == "terrain_id":
        if terrain_resolver is None:
            raise RequestError(
                "terrain.terrain_id",
                f"{msg.terrain_id!r} is not known here; send the terrain itself in-process",
                code="NOT_FOUND",
            )
        terrain = terrain_resolver(msg.terrain_id)
    else:
        terrain = decode_terrain(msg, limits.max_mesh_triangles, check=check)
    return AnimateSpec(characters=tuple(specs), terrain=terrain, avoidance=avoidance, constant_route=route)
