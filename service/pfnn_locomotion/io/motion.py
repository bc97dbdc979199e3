"""What the exporters write: one character's skeletal motion as plain arrays (service space: cm, Y up,
right-handed, facing +Z at rest), built from a `CharacterResult` or by `io.cycle`.

The hips (joint 0) carry the translation; every other joint its fixed offset at the character's scale and a
local rotation per frame. `root_cm`, when set, is root motion kept as a separate channel: the hips are then
relative to it (world hips = `root_cm + hips_cm`), so a game engine can drive the capsule from it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..engine.skeleton import Skeleton, default_skeleton, forward_kinematics


@dataclasses.dataclass
class Motion:
    """One character's animation at `fps` frames per second.

    `hips_cm [F,3]` joint 0's position (world, or relative to `root_cm` when that is set), `local_rot [F,31,4]`
    local rotations (w,x,y,z; joint 0's is global), `offsets_cm [31,3]` bone offsets at the character's scale,
    `root_cm [F,3] | None` the separate root-motion channel, `scale` the character's size / network size."""

    id: str
    fps: int
    hips_cm: np.ndarray
    local_rot: np.ndarray
    offsets_cm: np.ndarray
    root_cm: np.ndarray | None = None
    scale: float = 1.0

    @property
    def frame_count(self) -> int:
        return len(self.hips_cm)

    def world_hips_cm(self) -> np.ndarray:
        """`[F,3]` joint 0's world position (cm): the hips plus the root channel when there is one."""
        return self.hips_cm if self.root_cm is None else self.hips_cm + self.root_cm

    def joint_positions_cm(self, skeleton: Skeleton | None = None) -> np.ndarray:
        """`[F,31,3]` world joint positions (cm) by forward kinematics of the rotations and offsets."""
        sk = skeleton or default_skeleton()
        return forward_kinematics(sk, self.world_hips_cm(), self.local_rot, self.offsets_cm)[1]

    def bind_global(self, skeleton: Skeleton | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The bind pose (the skeleton's rest rotations at this character's offsets, hips at their rest
        offset): global rotations `[31,4]` and positions `[31,3]` cm. The demo mesh is modelled in it."""
        sk = skeleton or default_skeleton()
        return forward_kinematics(sk, self.offsets_cm[0], sk.rest_rotation, self.offsets_cm)


def motion_from_result(res) -> Motion:
    """A `pb.CharacterResult` as a `Motion` (hips in world cm, no separate root channel)."""
    F = res.frame_count
    offsets = np.asarray(res.bone_offsets_cm, np.float64).reshape(31, 3)
    sk = default_skeleton()
    rest_len = float(np.linalg.norm(sk.rest_translation_cm[2]))
    scale = float(np.linalg.norm(offsets[2]) / rest_len) if rest_len else 1.0
    return Motion(
        id=res.id,
        fps=int(res.fps),
        hips_cm=np.asarray(res.joint_positions_cm, np.float64).reshape(F, 31, 3)[:, 0].copy(),
        local_rot=np.asarray(res.joint_rotations, np.float64).reshape(F, 31, 4),
        offsets_cm=offsets,
        scale=scale,
    )


def matrices(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Rigid transforms `[...,4,4]` (column vectors: translation in the last column) from rotations
    `[...,4]` (w,x,y,z) and translations `[...,3]`."""
    from ..engine import quat

    m = np.zeros(rot.shape[:-1] + (4, 4))
    m[..., :3, :3] = quat.to_matrix(rot)
    m[..., :3, 3] = pos
    m[..., 3, 3] = 1.0
    return m
