"""The network skeleton as plain lists (no numpy) and its forward kinematics, for the DCC clients.

Service space: centimetres, Y up. Quaternions `(w, x, y, z)`; joint 0 (the hips) is the root, and
parents precede their children.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path

from .rotations import IDENTITY, quat_mul, quat_normalize, quat_rotate

N_JOINTS = 31


@dataclasses.dataclass(frozen=True)
class SkeletonDef:
    """The network skeleton: from the `Skeleton` message or `data/skeleton.json`."""

    names: tuple  # [31] joint names
    parents: tuple  # [31], -1 for the root
    rest_translation_cm: tuple  # [31] of (x, y, z): local offset from the parent
    rest_rotation: tuple  # [31] of (w, x, y, z): local rest rotation; joint 0's is global

    @classmethod
    def from_message(cls, msg) -> SkeletonDef:
        """From a `pfnn.locomotion.v1.Skeleton` message (the GetSkeleton answer)."""
        t = list(msg.rest_translation_cm)
        r = list(msg.rest_rotation)
        n = len(msg.joint_names)
        return cls(
            tuple(msg.joint_names),
            tuple(msg.parents),
            tuple(tuple(t[3 * j : 3 * j + 3]) for j in range(n)),
            tuple(quat_normalize(tuple(r[4 * j : 4 * j + 4])) for j in range(n)),
        )

    @classmethod
    def from_json(cls, data: dict) -> SkeletonDef:
        """From the dict of `pfnn_locomotion/data/skeleton.json`."""
        return cls(
            tuple(data["joint_names"]),
            tuple(data["parents"]),
            tuple(tuple(p) for p in data["rest_translation_cm"]),
            tuple(quat_normalize(tuple(q)) for q in data["rest_rotation_wxyz"]),
        )

    @classmethod
    def bundled(cls) -> SkeletonDef:
        """The skeleton shipped with the package (`data/skeleton.json`), for use without a server."""
        path = Path(__file__).resolve().parent.parent / "data" / "skeleton.json"
        return cls.from_json(json.loads(path.read_text()))

    def children(self, j: int) -> list:
        """Indices of joint j's children."""
        return [i for i, p in enumerate(self.parents) if p == j]

    def rest_global(self) -> tuple:
        """Rest-pose global rotations `[31] (w,x,y,z)` and positions `[31] (x,y,z)` (service cm), the
        root at its rest offset."""
        return forward_kinematics(
            self.parents, self.rest_translation_cm, self.rest_translation_cm[0], self.rest_rotation
        )


def forward_kinematics(
    parents: Sequence[int], offsets_cm: Sequence, root_position_cm: Sequence[float], local_rotations: Sequence
) -> tuple:
    """Global rotations `[J] (w,x,y,z)` and positions `[J] (x,y,z)` (cm) of one frame, from the root's
    world position, the local rotations `[J]` (joint 0's is global) and the bone offsets `[J] (x,y,z)`.
    Parents must precede their children (they do in the network skeleton)."""
    n = len(parents)
    g_rot = [IDENTITY] * n
    g_pos: list[tuple[float, ...]] = [(0.0, 0.0, 0.0)] * n
    g_rot[0] = tuple(local_rotations[0])
    g_pos[0] = tuple(root_position_cm)
    for j in range(1, n):
        p = parents[j]
        g_rot[j] = quat_mul(g_rot[p], local_rotations[j])
        off = quat_rotate(g_rot[p], offsets_cm[j])
        pp = g_pos[p]
        g_pos[j] = (pp[0] + off[0], pp[1] + off[1], pp[2] + off[2])
    return g_rot, g_pos
