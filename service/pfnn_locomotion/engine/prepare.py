"""Before the frame loop: each character's eased path, start state and plan, at network size.

Works on validated specs; lengths cross into network units once, through `units.to_network`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import cast

import numpy as np

from ..client.contract import INTERNAL_FPS
from . import facing as facing_mod
from . import gaits, layout
from .geometry import path as path_mod
from .geometry import terrain as terrain_mod
from .plan import Plan, Segment, build_plan
from .routes import network_key
from .specs import CharacterSpec, GridTerrain, Limits, Terrain
from .units import to_network

# A start pose farther than this from the path's first point walks there first (a lead-in), instead of
# starting on the path (the network cannot teleport).
LEAD_IN_MIN_CM = 5.0
# The frame loop's heightfield covers every path and start pose plus this margin (the trajectory looks
# 50 frames ahead and 25 cm to the sides; 3 m is well past both at any gait).
LOOP_TERRAIN_MARGIN_CM = 300.0


@dataclasses.dataclass
class Prepared:
    """One character ready for the frame loop; lengths at network size."""

    spec: CharacterSpec
    path: path_mod.EasedPath
    plan: Plan
    root_xz: np.ndarray  # [2]
    yaw: float
    local_pos: np.ndarray  # [31,3] root-local joint positions
    local_vel: np.ndarray  # [31,3] root-local joint velocities per frame
    lead_in_cm: float  # world cm walked before the drawn path starts
    segments: list[Segment] = dataclasses.field(default_factory=list)  # eased distances
    directing: facing_mod.Directing | None = None  # facings and turns in place (None: along the path)
    warnings: list[str] = dataclasses.field(default_factory=list)  # said in the result (e.g. by avoidance)
    route: str = "bins"  # constant mode's route through the network (`routes.ROUTES`), the request's

    @property
    def network_key(self) -> str:
        """What the frame loop asks `Network.evaluate` to run for this character (`routes.network_key`)."""
        return network_key(self.spec.mode, self.route)


def auto_corner_radius(spec: CharacterSpec) -> float:
    """Easing radius (world cm) from the fastest gait asked for: turning at most ~5 degrees per frame
    needs a radius of about speed / 0.09 rad; walking gives 40 cm, jogging 60 cm."""
    fastest = max([gaits.NATURAL_SPEED[s.gait] * s.speed_scale for s in spec.segments] + [gaits.NATURAL_SPEED["walk"]])
    return max(40.0, 21.0 * fastest)


def facing_from_pose(pose: np.ndarray) -> float:
    """Yaw (rad) of a pose `[31,3]` from its hips and shoulders (left minus right is the character's +X)."""
    across = (pose[layout.LEFT_SHOULDER] - pose[layout.RIGHT_SHOULDER]) + (
        pose[layout.LEFT_UP_LEG] - pose[layout.RIGHT_UP_LEG]
    )
    fwd = np.cross(across, [0.0, 1.0, 0.0])
    return float(np.arctan2(fwd[0], fwd[2]))


def _turn_into_root_frame(v: np.ndarray, yaw: float) -> np.ndarray:
    """World vectors `[31,3]` in the frame of a root facing `yaw`."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([v[:, 0] * c - v[:, 2] * s, v[:, 1], v[:, 0] * s + v[:, 2] * c], -1)


def prepare_character(spec: CharacterSpec, terrain: Terrain, limits: Limits, neutral_pos: np.ndarray) -> Prepared:
    """Ease the path, place the start state and solve the plan of one character (network size)."""
    net = to_network(spec, terrain, spec.corner_radius_cm or auto_corner_radius(spec))
    path_xz = net.path_xz
    lead = 0.0
    if net.pose is not None:
        root_xz = net.pose[0, [0, 2]].copy()
        lead = float(np.linalg.norm(root_xz - path_xz[0]))
        if lead > LEAD_IN_MIN_CM:
            path_xz = np.vstack([root_xz, path_xz])
        else:
            lead = 0.0
        yaw = facing_from_pose(net.pose)
        local = _turn_into_root_frame(net.pose - np.array([root_xz[0], net.ground_under_pose, root_xz[1]]), yaw)
        local_vel = np.zeros((31, 3)) if net.pose_velocity is None else _turn_into_root_frame(net.pose_velocity, yaw)
    else:
        root_xz = path_xz[0].copy()
        d = path_xz[1] - path_xz[0]
        yaw = float(np.arctan2(d[0], d[1]))
        local, local_vel = neutral_pos, np.zeros((31, 3))
    eased = path_mod.ease(path_xz, net.corner_radius)
    has_pose = net.pose is not None

    # Segment distances are along the drawn path: shift by the lead-in and map onto the eased path.
    def along_eased(d: float) -> float:
        return float(eased.to_eased(d + lead))

    plan_segments = [
        Segment(
            gait=s.gait,
            start_cm=along_eased(a),
            end_cm=along_eased(b),
            speed_scale=s.speed_scale,
            stand_frames=int(round(s.stand_seconds * INTERNAL_FPS)),
            arrival_frame_60=(s.arrival_frame * INTERNAL_FPS / spec.output_fps) if s.arrival_frame else None,
            index=s.index,
        )
        for s, (a, b) in zip(spec.segments, net.segment_bounds)
    ]
    directing, yaw = _directing(spec, eased, plan_segments, yaw, has_pose)
    settle = int(round(spec.settle_seconds * INTERNAL_FPS))
    plan = build_plan(eased, plan_segments, settle, spec.field, spec.output_fps, directing, limits.max_frames)
    warns = facing_mod.jog_off_path_warnings(
        directing.specs, plan_segments, eased.xz, eased.tangent, eased.s, spec.field
    )
    return Prepared(
        spec, eased, plan, root_xz, yaw, local, local_vel, lead * spec.scale, plan_segments, directing, warns
    )


def _spec_at(directing: facing_mod.Directing, segments: list[Segment], d: float) -> facing_mod.Spec:
    """The facing spec of the moving segment at eased distance `d` (along the path in a gap)."""
    for k, sg in enumerate(segments):
        if sg.gait != "stand" and sg.start_cm - 1e-6 <= d <= sg.end_cm + 1e-6:
            return directing.specs[k]
    return facing_mod.ALONG_PATH


def _facing_dir(spec: facing_mod.Spec, tangent: np.ndarray, pos: np.ndarray) -> complex:
    """The unit facing (complex) a spec asks for at a path point `pos [2]` with tangent `tangent [2]`."""
    k = np.array(spec[0])
    out = facing_mod.directions(k, np.array(spec[1]), np.array(complex(*tangent)), np.array(complex(*pos)))
    return complex(out)


def _directing(
    spec: CharacterSpec, eased: path_mod.EasedPath, segments: list[Segment], yaw: float, has_pose: bool
) -> tuple[facing_mod.Directing, float]:
    """The character's facings at network size and its start yaw: without a pose it starts facing the way
    its first segment asks; with one, a start more than `turn_in_place_deg` off turns on the spot first."""
    sc = spec.scale
    specs: list[facing_mod.Spec] = []
    for sg in spec.segments:
        if sg.facing == "fixed":
            specs.append((facing_mod.FIXED, facing_mod.yaw_dir(sg.facing_yaw_rad)))
        elif sg.facing == "target" and sg.facing_target_cm is not None:
            specs.append((facing_mod.TARGET, complex(*sg.facing_target_cm) / sc))
        else:
            specs.append((facing_mod.KINDS[sg.facing], 0j))
    d = facing_mod.Directing(specs=tuple(specs))
    first = _spec_at(d, segments, 0.0)
    want = _facing_dir(first, eased.tangent[0], eased.xz[0])
    turn = blend = 0
    if not has_pose:
        yaw = float(np.arctan2(want.real, want.imag)) if first != facing_mod.ALONG_PATH else yaw
        start = first
    else:
        angle = float(np.angle(want / facing_mod.yaw_dir(yaw)))
        start = first
        if abs(angle) > np.radians(spec.turn_in_place_deg) + 1e-9 and spec.turn_in_place_deg < 180.0:
            turn, blend = facing_mod.turn_frames(angle)
            start = (facing_mod.FIXED, facing_mod.yaw_dir(yaw))
    end: facing_mod.Spec | None = None
    end_turn = end_blend = 0
    if spec.end_yaw_rad is not None or spec.end_target_cm is not None:
        if spec.end_yaw_rad is not None:
            end = (facing_mod.FIXED, facing_mod.yaw_dir(spec.end_yaw_rad))
        else:
            end = (facing_mod.TARGET, complex(*spec.end_target_cm) / sc)  # type: ignore[misc]
        last = _spec_at(d, segments, float(eased.length))
        a = _facing_dir(last, eased.tangent[-1], eased.xz[-1])
        b = _facing_dir(end, eased.tangent[-1], eased.xz[-1])
        end_turn, end_blend = facing_mod.turn_frames(float(np.angle(b / a)))
    return (
        dataclasses.replace(
            d,
            start=start,
            end=end,
            turn_start_frames=turn,
            turn_start_blend=blend,
            turn_end_frames=end_turn,
            turn_end_blend=end_blend,
        ),
        yaw,
    )


def loop_terrain_for(
    terrain: Terrain, specs: tuple[CharacterSpec, ...], check: Callable[[], None] | None = None
) -> GridTerrain:
    """The sampler the frame loop reads every frame: a mesh is rasterised to a heightfield over the region
    the characters can reach (the exact mesh still serves foot IK). `check()` may raise to stop."""
    if not isinstance(terrain, terrain_mod.MeshTerrain):
        return cast(GridTerrain, terrain)  # flat ground or a heightfield: the meshes are the only non-grid terrains
    allp = np.vstack([s.path_xz_cm for s in specs] + [s.pose_cm[:, [0, 2]] for s in specs if s.pose_cm is not None])
    lo, hi = allp.min(0) - LOOP_TERRAIN_MARGIN_CM, allp.max(0) + LOOP_TERRAIN_MARGIN_CM
    return terrain_mod.to_heightfield(terrain, (lo[0], hi[0]), (lo[1], hi[1]), check=check)
