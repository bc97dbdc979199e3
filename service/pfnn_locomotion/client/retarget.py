"""Retargeting the network's motion onto an artist's own rig: plain Python, shared by both DCC clients.

Why here and not in the service: the rig's rest pose, bone orientations and hierarchy live in the DCC
and differ per scene, while the service only needs one number from them (`CharacterRequest.scale`, the
rig's leg length over the network's), so it stays rig-agnostic, its results stay cacheable and
comparable, and a map edit never needs a new server. The client reads its rig into a `RigRest` (service
space: cm, Y up, world), picks a joint map (`rig_presets`, auto-detected by bone names, or the artist's
own), and `Retarget.solve` turns a `CharacterResult` into per-bone rotations for that rig.

How (per frame):
1. Rest poses are matched once: the rig is turned about +Y to face the network's +Z (from its thighs),
   and each mapped bone gets a swing `A_j` taking its rest direction onto the network's rest direction
   of the same limb (an A-pose arm onto the network's near T-pose arm).
2. Rotations carry over as world-space offsets from rest: `G_b(t) = R_j(t) R0_j^-1 A_j Y S_b` (R: the
   network joint's global rotation, R0 its rest; S_b: the rig bone's rest frame), so the rig keeps its
   own bone orientations, rolls and proportions. Unmapped bones keep their rest local rotation.
3. The hips bone is placed so that the middle of the rig's hip joints sits on the network's (whose motion
   the service already scaled by `scale`).
4. Feet: a two-joint IK turns thigh and shin so that each ankle lands on the network's ankle; the foot
   keeps its retargeted orientation. Bone lengths never change (rotations only, plus the hips' location).
"""

from __future__ import annotations

import dataclasses
import math

from . import rig_presets
from .joint_map import (
    MAP_PROPERTY,
    MAYA_MAP_ATTRIBUTE,
    Detection,
    MapError,
    check_map,
    choose_map,
    detect_preset,
    map_from_json,
    map_to_json,
    mapping_rows,
    missing_bones_message,
    resolve_preset,
)
from .rotations import (
    IDENTITY,
    Quat,
    make_continuous,
    quat_between,
    quat_conj,
    quat_from_yaw,
    quat_mul,
    quat_rotate,
    two_joint_ik,
    vadd,
    vmean,
    vnorm,
    vsub,
)

# The joint-map API lives in joint_map.py; the clients reach it through this module too.
__all__ = [
    "MAP_PROPERTY",
    "MAYA_MAP_ATTRIBUTE",
    "Detection",
    "MapError",
    "Retarget",
    "RetargetFrames",
    "RigRest",
    "check_map",
    "choose_map",
    "detect_preset",
    "leg_length",
    "map_from_json",
    "map_to_json",
    "mapping_rows",
    "missing_bones_message",
    "resolve_preset",
]

_EPS_CM = 0.01


# -------------------------------------------------------------------------------------- the rig's rest


@dataclasses.dataclass(frozen=True)
class RigRest:
    """A rig in its bind/rest pose, in service space (cm, Y up, world).

    `frames[b]`: the bone's rest frame (w,x,y,z), taking bone-local vectors to world; `heads_cm[b]`: its
    head (the joint it turns about); `tails_cm[b]`: a point down the bone (Blender's tail, the mean of a
    Maya joint's children) or None; `parents[b]`: index or -1, in any order."""

    names: tuple
    parents: tuple
    frames: tuple
    heads_cm: tuple
    tails_cm: tuple

    def index(self, name: str) -> int:
        return self.names.index(name)


def _yaw(v):
    return math.atan2(v[0], v[2])


def leg_length(heads, chains) -> float:
    """Summed thigh + shin lengths (cm) of `chains` [(hip, knee, ankle) indices] over `heads`."""
    return sum(vnorm(vsub(heads[k], heads[h])) + vnorm(vsub(heads[a], heads[k])) for h, k, a in chains)


# ---------------------------------------------------------------------------------------- retargeting


@dataclasses.dataclass
class RetargetFrames:
    """A result solved for a rig. `bones`: the keyed bone indices (the hips bone first: mapped bones and
    the unmapped ones between them); `local_rotations[k][f]`: bone k's frame in its parent's frame
    (`G_parent^-1 G_bone`, the parent's rest frame for the hips' parent); `hips_head_cm[f]`: the hips
    bone's world head; `heads_cm[f][b]`: every bone's world head (for checks and benchmarks)."""

    bones: tuple
    names: tuple
    local_rotations: list
    hips_head_cm: list
    heads_cm: list

    @property
    def frame_count(self) -> int:
        return len(self.hips_head_cm)


class Retarget:
    """The constants that carry the network's motion onto one rig with one joint map.

    `sk`: the network `SkeletonDef`; `rig`: its `RigRest`; `joint_map`: {network joint: rig bone}, checked
    by `check_map`. `scale` is what the request's `CharacterRequest.scale` must be (leg length ratio)."""

    def __init__(self, sk, rig: RigRest, joint_map: dict, rig_name: str = "the rig"):
        self.sk, self.rig = sk, rig
        joint_map = check_map(joint_map, sk.names, rig.names, rig_name)
        j_index = {n: i for i, n in enumerate(sk.names)}
        self.bone_joint = {rig.index(b): j_index[j] for j, b in joint_map.items()}  # rig bone -> net joint
        self.joint_bone = {j: b for b, j in self.bone_joint.items()}
        self.hips = self.joint_bone[0]
        n = len(rig.names)
        children: list[list[int]] = [[] for _ in range(n)]
        for b, p in enumerate(rig.parents):
            if p >= 0:
                children[p].append(b)
        self.order = []
        todo = [b for b in range(n) if rig.parents[b] < 0]
        while todo:
            b = todo.pop()
            self.order.append(b)
            todo.extend(children[b])
        self.under = set()
        todo = [self.hips]
        while todo:
            b = todo.pop()
            self.under.add(b)
            todo.extend(children[b])
        outside = [rig.names[b] for b in self.bone_joint if b not in self.under]
        if outside:
            raise MapError(
                f"the bones {', '.join(outside)} are not under the hips bone '{rig.names[self.hips]}' in "
                f"{rig_name}'s hierarchy: map bones of one skeleton, with the hips as their root"
            )
        self._rest_constants(j_index, rig_name)

    def _rest_constants(self, j_index, rig_name):
        sk, rig = self.sk, self.rig
        g0, p0 = sk.rest_global()
        self.legs = [tuple(self.joint_bone[j_index[n]] for n in chain) for chain in rig_presets.LEG_CHAINS]
        net_legs = [tuple(j_index[n] for n in chain) for chain in rig_presets.LEG_CHAINS]
        net_len = leg_length(p0, net_legs)
        rig_len = leg_length(rig.heads_cm, self.legs)
        if rig_len < 1.0:
            raise MapError(
                f"{rig_name}'s legs ({', '.join(rig.names[b] for b in self.legs[0])}) have no length: "
                "check the leg bones' heads"
            )
        ratio = rig_len / net_len
        self.scale = 1.0 if abs(ratio - 1.0) < 1e-4 else ratio
        # the rig turned about +Y to face the network's +Z (left side on +X), from the hip joints
        lat_rig = vsub(rig.heads_cm[self.legs[0][0]], rig.heads_cm[self.legs[1][0]])
        lat_net = vsub(p0[net_legs[0][0]], p0[net_legs[1][0]])
        self.turn = quat_from_yaw(_yaw((-lat_net[2], 0.0, lat_net[0])) - _yaw((-lat_rig[2], 0.0, lat_rig[0])))
        swing: dict[int, Quat] = {}
        for j in range(len(sk.names)):  # parents first: an end joint inherits its parent's swing
            if j not in self.joint_bone:
                continue
            swing[j] = IDENTITY if j == 0 else self._swing(j, g0, p0, swing)
        self.m_const = {}
        for b, j in self.bone_joint.items():
            k = quat_mul(swing[j], quat_mul(self.turn, rig.frames[b]))
            self.m_const[b] = quat_mul(quat_conj(g0[j]), k)
        self.rest_local, self.offset = {}, {}
        for b in range(len(rig.names)):
            p = rig.parents[b]
            parent_frame = rig.frames[p] if p >= 0 else IDENTITY
            self.rest_local[b] = quat_mul(quat_conj(parent_frame), rig.frames[b])
            if p >= 0:
                self.offset[b] = quat_rotate(quat_conj(parent_frame), vsub(rig.heads_cm[b], rig.heads_cm[p]))
        keyed = set(self.bone_joint)
        for b in list(self.bone_joint):
            p = rig.parents[b]
            while b != self.hips and p >= 0 and p not in keyed:
                keyed.add(p)
                b, p = p, rig.parents[p]
        self.keyed = tuple([self.hips] + [b for b in self.order if b in keyed and b != self.hips])

    def _swing(self, j, g0, p0, swing):
        """Rest swing of joint j's rig bone onto the network's limb direction (see the module text)."""
        sk, rig = self.sk, self.rig
        b = self.joint_bone[j]
        head = rig.heads_cm[b]
        targets, todo = [], list(sk.children(j))
        while todo:
            c = todo.pop()
            cb = self.joint_bone.get(c)
            if cb is not None and vnorm(vsub(p0[c], p0[j])) > _EPS_CM and vnorm(vsub(rig.heads_cm[cb], head)) > _EPS_CM:
                targets.append(c)
            else:
                todo.extend(sk.children(c))
        d_net = d_rig = None
        if targets:
            d_net = vsub(vmean([p0[c] for c in targets]), p0[j])
            d_rig = vsub(vmean([rig.heads_cm[self.joint_bone[c]] for c in targets]), head)
        elif rig.tails_cm[b] is not None and vnorm(vsub(rig.tails_cm[b], head)) > _EPS_CM:
            ends, todo = [], list(sk.children(j))
            while todo:
                c = todo.pop()
                if vnorm(vsub(p0[c], p0[j])) > _EPS_CM:
                    ends.append(p0[c])
                else:
                    todo.extend(sk.children(c))
            if ends:
                d_net, d_rig = vsub(vmean(ends), p0[j]), vsub(rig.tails_cm[b], head)
        if d_net is None or d_rig is None or vnorm(d_net) < _EPS_CM or vnorm(d_rig) < _EPS_CM:
            p = sk.parents[j]
            while p >= 0 and p not in swing:
                p = sk.parents[p]
            return swing[p] if p >= 0 else IDENTITY
        return quat_between(quat_rotate(self.turn, d_rig), d_net)

    # ---- per frame
    def _fk(self, G, P, hips_head):
        rig = self.rig
        for b in self.order:
            p = rig.parents[b]
            if b not in self.bone_joint:
                G[b] = quat_mul(G[p], self.rest_local[b]) if b in self.under else rig.frames[b]
            if b == self.hips:
                P[b] = hips_head
            elif b in self.under:
                P[b] = vadd(P[p], quat_rotate(G[p], self.offset[b]))
            else:
                P[b] = rig.heads_cm[b]

    def solve(self, result, foot_ik: bool = True) -> RetargetFrames:
        """Per-frame rotations of the keyed bones and the hips' head for `result` (a CharacterResult of a
        request sent with `scale=self.scale`). ValueError on an incomplete result."""
        sk, rig = self.sk, self.rig
        nj = len(sk.names)
        F = int(result.frame_count)
        rot, pos = result.joint_rotations, result.joint_positions_cm
        if len(rot) != F * nj * 4 or len(pos) != F * nj * 3:
            raise ValueError(
                f"result '{result.id}': expected {F} frames of {nj} joints, got "
                f"{len(rot) // (4 * nj)} rotations and {len(pos) // (3 * nj)} positions"
            )
        ups = [self.sk.names.index(c[0]) for c in rig_presets.LEG_CHAINS]
        ankles = [self.sk.names.index(c[2]) for c in rig_presets.LEG_CHAINS]
        g0_root_inv = quat_conj(sk.rest_global()[0][0])
        n = len(rig.names)
        locals_: list[list[Quat]] = [[] for _ in self.keyed]  # [keyed bone][frame]
        hips_heads: list[tuple] = []
        heads: list[list[tuple]] = []
        gn = [IDENTITY] * nj
        for f in range(F):
            o = 4 * f * nj
            for j in range(nj):
                q = (rot[o + 4 * j], rot[o + 4 * j + 1], rot[o + 4 * j + 2], rot[o + 4 * j + 3])
                gn[j] = q if j == 0 else quat_mul(gn[sk.parents[j]], q)

            def net_pos(j, f=f):
                return (pos[3 * (f * nj + j)], pos[3 * (f * nj + j) + 1], pos[3 * (f * nj + j) + 2])

            G = [IDENTITY] * n
            P: list[tuple] = [()] * n  # every bone's head: _fk sets them all (self.order holds every bone)
            for b, j in self.bone_joint.items():
                G[b] = quat_mul(gn[j], self.m_const[b])
            self._fk(G, P, (0.0, 0.0, 0.0))
            shift = vsub(vmean([net_pos(j) for j in ups]), vmean([P[leg[0]] for leg in self.legs]))
            if foot_ik:
                for b in self.under:
                    P[b] = vadd(P[b], shift)
                forward = quat_rotate(quat_mul(gn[0], g0_root_inv), (0.0, 0.0, 1.0))
                for (a, k, c), ankle in zip(self.legs, ankles):
                    two_joint_ik(G, P, a, k, c, net_pos(ankle), forward)
            self._fk(G, P, shift)
            for i, b in enumerate(self.keyed):
                p = rig.parents[b]
                parent = G[p] if p >= 0 else IDENTITY
                locals_[i].append(quat_mul(quat_conj(parent), G[b]))
            hips_heads.append(P[self.hips])
            heads.append(P)
        for series in locals_:
            make_continuous(series)
        return RetargetFrames(self.keyed, tuple(rig.names[b] for b in self.keyed), locals_, hips_heads, heads)
