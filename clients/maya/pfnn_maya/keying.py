"""From a service result to Maya key channels, and from a Maya rig to the request's pose: pure Python.

The rig is read into a `Rig` (plain values, API units: cm, radians) by `maya_scene`; this module decides
what to key. Per frame: the root joint's `translate` (parent space) and every present joint's `rotate`,
as `inverse(jointOrient) * local * inverse(rotateAxis)` in the joint's own rotate order.
"""

from __future__ import annotations

import dataclasses
import math

from pfnn_locomotion.client.dcc_core import IDENTITY, N_JOINTS, quat_conj, quat_mul, quat_rotate

from . import rig_math
from .errors import UserError
from .units import Space


@dataclasses.dataclass(frozen=True)
class Transform:
    """A rigid transform with uniform scale, world space, cm: `p_world = t + s * rotate(q, p_local)`."""
    rotation: tuple = IDENTITY
    translation_cm: tuple = (0.0, 0.0, 0.0)
    scale: float = 1.0

    def inverse_point(self, p_cm):
        d = tuple(p_cm[k] - self.translation_cm[k] for k in range(3))
        r = quat_rotate(quat_conj(self.rotation), d)
        return tuple(c / self.scale for c in r)


@dataclasses.dataclass(frozen=True)
class RigJoint:
    node: str                   # the Maya node name (full path)
    rotate_order: int           # Maya's enum, 0 = xyz
    joint_orient: tuple         # quaternion of `jointOrient`
    rotate_axis: tuple          # quaternion of `rotateAxis`
    world_position_cm: tuple    # Maya world space, cm (API units)


@dataclasses.dataclass(frozen=True)
class Rig:
    """The network's 31 joints found on a Maya rig; `joints[j]` is None for an omitted weak joint."""
    joints: tuple
    root_parent: Transform      # world transform of the root joint's parent (identity under the world)
    space: Space

    @property
    def root(self) -> RigJoint:
        return self.joints[0]


@dataclasses.dataclass
class Channel:
    node: str
    attribute: str              # "translateX", "rotateY", ...
    angular: bool               # radians (animCurveTA) or cm (animCurveTL)
    values: list                # [F] internal units


@dataclasses.dataclass
class KeyPlan:
    frames: list                # [F] scene frames (UI time unit)
    channels: list              # [Channel]

    @property
    def key_count(self) -> int:
        return len(self.frames) * len(self.channels)


def match_joints(names, weak_joints, candidates):
    """Map the network's joint names onto Maya nodes.

    `candidates`: {short name (namespace stripped): node} of the joints under the character root. A rig
    may prefix every name the same way (`pfnn_Hips`): the prefix is what precedes `Hips`. Returns [31]
    node names, None for a missing weak joint; a missing other joint is a UserError naming it."""
    prefix = None
    for short in candidates:
        if short.endswith(names[0]):
            prefix = short[: len(short) - len(names[0])]
            break
    if prefix is None:
        raise UserError(f"no joint named '{names[0]}' under the character root: pick the root of a skeleton "
                        f"made by 'Create PFNN skeleton' (or one with the same 31 joint names)")
    out, missing = [], []
    for j, name in enumerate(names):
        node = candidates.get(prefix + name)
        if node is None and j not in weak_joints:
            missing.append(prefix + name)
        out.append(node)
    if missing:
        raise UserError(f"the character is missing {len(missing)} joint(s): {', '.join(missing)}; rebuild it "
                        f"with 'Create PFNN skeleton'")
    return out


def character_scale(sk, rig: Rig) -> float:
    """Rig size / network size from the legs' world lengths (hip to knee to heel, both sides); 1.0 when
    within half a percent."""
    chains = [(2, 3, 4), (7, 8, 9)]
    rig_len, net_len = 0.0, 0.0
    for chain in chains:
        for a, b in zip(chain, chain[1:]):
            if rig.joints[a] is None or rig.joints[b] is None:
                return 1.0
            pa, pb = rig.joints[a].world_position_cm, rig.joints[b].world_position_cm
            rig_len += math.dist(pa, pb)
            net_len += math.sqrt(sum(c * c for c in sk.rest_translation_cm[b]))
    ratio = rig_len / net_len if net_len > 0 else 1.0
    if ratio <= 1e-3:
        raise UserError("the character's legs have no length: check the joints' translations")
    return 1.0 if abs(ratio - 1.0) < 0.005 else ratio


def pose_service_cm(rig: Rig):
    """Flat [31*3] world joint positions in service space, or None when a weak joint is omitted (the
    service then starts from its rest pose at the path start)."""
    if any(j is None for j in rig.joints):
        return None
    out = []
    for j in rig.joints:
        out.extend(rig.space.point_to_service(j.world_position_cm))
    return out


def _rig_local_rotations(sk, rig: Rig, rot, f):
    """Frame f's local rotation for each present rig joint: the network local rotation composed with
    those of omitted ancestors between it and its rig parent; joint 0's in its parent's space."""
    base = 4 * f * N_JOINTS
    net = [tuple(rot[base + 4 * j: base + 4 * j + 4]) for j in range(N_JOINTS)]
    out = [None] * N_JOINTS
    # Root: the service's global rotation into Maya world (B^-1), then into the root parent's space.
    to_maya = quat_conj(rig.space.basis_q)
    out[0] = quat_mul(quat_conj(rig.root_parent.rotation), quat_mul(to_maya, net[0]))
    for j in range(1, N_JOINTS):
        if rig.joints[j] is None:
            continue
        q, p = net[j], sk.parents[j]
        while p > 0 and rig.joints[p] is None:
            q = quat_mul(net[p], q)
            p = sk.parents[p]
        out[j] = q
    return out


def key_plan(sk, rig: Rig, result, start_frame: float, scene_fps: float) -> KeyPlan:
    """Key channels reproducing `result` (a CharacterResult) on `rig`, its frame 0 at `start_frame`.
    Result frames at `result.fps` land on scene frames `start_frame + f * scene_fps / result.fps`."""
    F = int(result.frame_count)
    rot, pos = result.joint_rotations, result.joint_positions_cm
    if F < 1 or len(rot) != F * N_JOINTS * 4 or len(pos) != F * N_JOINTS * 3:
        raise UserError(f"the server sent an incomplete result ({F} frames, {len(rot) // (4 * N_JOINTS)} "
                        f"rotations): run again, and report it if it repeats")
    fps = result.fps or 60
    frames = [start_frame + f * scene_fps / fps for f in range(F)]
    root_t = [[0.0] * F for _ in range(3)]
    eulers = {j: [] for j in range(N_JOINTS) if rig.joints[j] is not None}
    for f in range(F):
        o = 3 * f * N_JOINTS
        world = rig.space.point_from_service((pos[o], pos[o + 1], pos[o + 2]))
        local = rig.root_parent.inverse_point(world)
        for k in range(3):
            root_t[k][f] = local[k]
        locals_ = _rig_local_rotations(sk, rig, rot, f)
        for j, series in eulers.items():
            rj = rig.joints[j]
            order = rig_math.ROTATE_ORDERS[rj.rotate_order]
            e = rig_math.euler_from_quat(rig_math.rotate_values(locals_[j], rj.joint_orient, rj.rotate_axis),
                                         order)
            series.append(rig_math.euler_near(e, series[-1], order) if series else e)
    channels = [Channel(rig.root.node, "translate" + "XYZ"[k], False, root_t[k]) for k in range(3)]
    for j, series in eulers.items():
        for k in range(3):
            channels.append(Channel(rig.joints[j].node, "rotate" + "XYZ"[k], True, [e[k] for e in series]))
    return KeyPlan(frames, channels)
