"""From a Maya rig to the retargeting's rest pose, and from solved frames to Maya key channels: pure Python.

The rig (the PFNN skeleton or an artist's: Mixamo, HumanIK, ...) is read into a `Rig` (plain values, API
units: cm, radians) by `scene_read`; the shared `retarget` core solves the motion for it; this module
decides what to key (`keys` writes it). Per frame: the hips joint's `translate` (parent space) and every keyed joint's
`rotate`, as `inverse(jointOrient) * local * inverse(rotateAxis)` in the joint's own rotate order.
"""

from __future__ import annotations

import dataclasses

from pfnn_locomotion.client import contract, retarget
from pfnn_locomotion.client.rotations import IDENTITY, quat_conj, quat_mul, quat_rotate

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
    """One joint's attributes as read (API units: cm, radians); `parent` indexes `Rig.joints`, -1 for a
    joint whose parent is not a joint of the rig."""

    node: str  # the Maya node name (full path)
    name: str  # its short name, namespace included (`mixamorig:Hips`)
    parent: int
    translate_cm: tuple
    rotate: tuple  # Euler radians in `rotate_order`
    rotate_order: int  # Maya's enum, 0 = xyz
    joint_orient: tuple  # quaternion of `jointOrient`
    rotate_axis: tuple  # quaternion of `rotateAxis`


@dataclasses.dataclass(frozen=True)
class Rig:
    """The joints at and under the character root; `top_parents[i]` is the world transform of joint i's
    parent when that parent is not a joint of the rig (identity under the world)."""

    joints: tuple
    top_parents: dict
    space: Space

    @property
    def names(self) -> tuple:
        return tuple(j.name for j in self.joints)


def _local_rotation(joint: RigJoint, rotate=None):
    r = rig_math.quat_from_euler(joint.rotate if rotate is None else rotate, rig_math.ROTATE_ORDERS[joint.rotate_order])
    return quat_mul(quat_mul(joint.joint_orient, r), joint.rotate_axis)


def world_transforms(rig: Rig, rest: dict | None = None):
    """Maya-world rotation and position (cm) of every joint: with its current attributes, or with the
    `translate`/`rotate` values in `rest` ({name: [tx, ty, tz, rx, ry, rz]}, cm and radians) where given."""
    rest = rest or {}
    n = len(rig.joints)
    rot: list[tuple | None] = [None] * n
    pos: list[tuple | None] = [None] * n
    done = 0
    while done < n:
        for i, j in enumerate(rig.joints):
            if rot[i] is not None or (j.parent >= 0 and rot[j.parent] is None):
                continue
            values = rest.get(j.name)
            t = tuple(values[:3]) if values else j.translate_cm
            q = _local_rotation(j, tuple(values[3:]) if values else None)
            if j.parent >= 0:
                p_rot, p_pos, p_scale = rot[j.parent], pos[j.parent], 1.0
            else:
                top = rig.top_parents[i]
                p_rot, p_pos, p_scale = top.rotation, top.translation_cm, top.scale
            rot[i] = quat_mul(p_rot, q)
            off = quat_rotate(p_rot, t)
            pos[i] = tuple(p_pos[k] + p_scale * off[k] for k in range(3))
            done += 1
    return rot, pos


def rig_rest(rig: Rig, rest: dict | None = None) -> retarget.RigRest:
    """The rig's rest pose in service space for the retargeting (see `world_transforms` for `rest`); a
    joint's tail is the mean of its children's heads."""
    rot, pos = world_transforms(rig, rest)
    basis = rig.space.basis_q
    heads = tuple(rig.space.point_to_service(p) for p in pos)
    kids: dict[int, list[tuple]] = {}
    for i, j in enumerate(rig.joints):
        if j.parent >= 0:
            kids.setdefault(j.parent, []).append(heads[i])
    tails = tuple(
        tuple(sum(c[k] for c in kids[i]) / len(kids[i]) for k in range(3)) if i in kids else None
        for i in range(len(rig.joints))
    )
    return retarget.RigRest(
        rig.names, tuple(j.parent for j in rig.joints), tuple(quat_mul(basis, q) for q in rot), heads, tails
    )


def rest_values(rig: Rig, indices) -> dict:
    """{name: [tx, ty, tz, rx, ry, rz]} of the given joints now (cm, radians), to store as their rest."""
    return {rig.joints[i].name: list(rig.joints[i].translate_cm) + list(rig.joints[i].rotate) for i in indices}


def pose_service_cm(sk, rig: Rig, joint_map: dict):
    """Flat [31*3] current world positions of the network's joints in service space when every joint is
    mapped (the PFNN skeleton), else None (the service then starts from its rest pose at the path start)."""
    if len(joint_map) != len(sk.names):
        return None
    _, pos = world_transforms(rig)
    index = {n: i for i, n in enumerate(rig.names)}
    out: list[float] = []
    for name in sk.names:
        out.extend(rig.space.point_to_service(pos[index[joint_map[name]]]))
    return out


@dataclasses.dataclass
class Channel:
    node: str
    attribute: str  # "translateX", "rotateY", ...
    angular: bool  # radians (animCurveTA) or cm (animCurveTL)
    values: list  # [F] internal units


@dataclasses.dataclass
class KeyPlan:
    frames: list  # [F] scene frames (UI time unit)
    channels: list  # [Channel]

    @property
    def key_count(self) -> int:
        return len(self.frames) * len(self.channels)


def key_plan(
    solver: retarget.Retarget,
    frames: retarget.RetargetFrames,
    rig: Rig,
    result,
    start_frame: float,
    scene_fps: float,
    rest: dict | None = None,
) -> KeyPlan:
    """Key channels for `frames` (solved by `solver` from `result`) on `rig`: the hips joint's `translate`
    (parent space) and every keyed joint's `rotate`, as `inverse(jointOrient) * local * inverse(rotateAxis)`
    in its own rotate order, Euler-continuous. Result frames at `result.fps` land on scene frames
    `start_frame + f * scene_fps / result.fps`."""
    F = frames.frame_count
    if F < 1:
        raise UserError("the server sent an empty result: run again, and report it if it repeats")
    fps = result.fps or contract.INTERNAL_FPS
    times = [start_frame + f * scene_fps / fps for f in range(F)]
    hips = solver.hips
    rot, pos = world_transforms(rig, rest)
    hj = rig.joints[hips]
    if hj.parent >= 0:
        parent = Transform(rot[hj.parent], pos[hj.parent], 1.0)
    else:
        parent = rig.top_parents[hips]
    # a top-level hips: its solved local is relative to world (service axes), rotate it into the parent's
    to_parent = quat_conj(quat_mul(rig.space.basis_q, parent.rotation)) if hj.parent < 0 else IDENTITY
    root_t = [[0.0] * F for _ in range(3)]
    for f, head in enumerate(frames.hips_head_cm):
        local = parent.inverse_point(rig.space.point_from_service(head))
        for k in range(3):
            root_t[k][f] = local[k]
    channels = [Channel(hj.node, "translate" + "XYZ"[k], False, root_t[k]) for k in range(3)]
    for i, b in enumerate(frames.bones):
        rj = rig.joints[b]
        order = rig_math.ROTATE_ORDERS[rj.rotate_order]
        series: list[tuple] = []
        for q in frames.local_rotations[i]:
            if b == hips:
                q = quat_mul(to_parent, q)
            e = rig_math.euler_from_quat(rig_math.rotate_values(q, rj.joint_orient, rj.rotate_axis), order)
            series.append(rig_math.euler_near(e, series[-1], order) if series else e)
        for k in range(3):
            channels.append(Channel(rj.node, "rotate" + "XYZ"[k], True, [e[k] for e in series]))
    return KeyPlan(times, channels)
