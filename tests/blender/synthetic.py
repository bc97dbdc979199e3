"""Synthetic CharacterResult messages: random but valid poses (FK of the shared core), for keying tests
that need no server."""

from __future__ import annotations

import math
import random

from pfnn_locomotion.client.rotations import quat_mul
from pfnn_locomotion.client.skeleton import N_JOINTS, SkeletonDef, forward_kinematics
from pfnn_locomotion.proto import locomotion_pb2 as pb


def character_result(
    frames: int,
    seed: int = 1,
    max_angle_rad: float = 0.6,
    start_cm=(100.0, 95.0, 200.0),
    step_cm=(10.0, 0.0, -5.0),
    fps: int = 60,
    scale: float = 1.0,
):
    """`frames` frames of a character walking along `step_cm` per frame with every joint turned from its
    rest rotation by up to `max_angle_rad` about a random axis; positions are the FK of the rotations."""
    sk = SkeletonDef.bundled()
    offsets = [tuple(scale * c for c in t) for t in sk.rest_translation_cm]
    rng = random.Random(seed)
    res = pb.CharacterResult(id="synthetic", fps=fps, frame_count=frames)
    rot: list[float] = []
    pos: list[float] = []
    for f in range(frames):
        local = []
        for j in range(N_JOINTS):
            axis = [rng.gauss(0.0, 1.0) for _ in range(3)]
            n = math.sqrt(sum(a * a for a in axis))
            angle = rng.uniform(-max_angle_rad, max_angle_rad)
            turn = (math.cos(angle / 2), *(a / n * math.sin(angle / 2) for a in axis))
            local.append(quat_mul(sk.rest_rotation[j], turn))
        root = tuple(start_cm[k] + step_cm[k] * f for k in range(3))
        _, g_pos = forward_kinematics(sk.parents, offsets, root, local)
        rot.extend(c for q in local for c in q)
        pos.extend(c for p in g_pos for c in p)
    res.joint_rotations.extend(rot)
    res.joint_positions_cm.extend(pos)
    res.bone_offsets_cm.extend(c for t in offsets for c in t)
    return res
