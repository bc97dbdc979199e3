"""What to key on a Blender armature for a retargeted result, in plain Python (no bpy): per pose bone a
quaternion relative to its rest, and the hips' pose location. `keys` writes them into the scene.

Blender's pose rule: a pose bone's `rotation_quaternion` is its rotation from rest in its own rest frame
(`rest_local^-1 local`), and its `location` is in its rest axes, in armature units.
"""

from __future__ import annotations

import dataclasses

from ._deps import axes, retarget, rotations


@dataclasses.dataclass
class PoseKeys:
    """Keys for a rig, ready for `keyframe_points.foreach_set("co", ...)`: frame numbers `[F]` and
    per-channel values. `root_location[c]` is channel c (x, y, z) of the first bone's pose location for
    every frame (armature units); `rotations[k][c]` is channel c (w, x, y, z) of bone k's pose quaternion."""

    frames: list
    root_location: list  # [3][F]
    rotations: list  # [bones][4][F]

    @property
    def frame_count(self) -> int:
        return len(self.frames)


def pose_keys(
    solver: retarget.Retarget, frames: retarget.RetargetFrames, object_scale: float = 1.0, first_frame: int = 1
) -> PoseKeys:
    """`PoseKeys` for the pose bones `frames.names` (hips first), solved by `solver`, on an armature object
    of uniform `object_scale`, keyed from scene frame `first_frame` on."""
    F = frames.frame_count
    quats = []
    for i, b in enumerate(frames.bones):
        inv = rotations.quat_conj(solver.rest_local[b])
        qs = [rotations.quat_mul(inv, q) for q in frames.local_rotations[i]]
        quats.append([[q[c] for q in qs] for c in range(4)])
    to_bone = rotations.quat_conj(solver.rig.frames[solver.hips])
    rest = solver.rig.heads_cm[solver.hips]
    k = 1.0 / (axes.CM_PER_M * object_scale)
    loc = [[0.0] * F for _ in range(3)]
    for f, head in enumerate(frames.hips_head_cm):
        d = rotations.quat_rotate(to_bone, rotations.vsub(head, rest))
        loc[0][f], loc[1][f], loc[2][f] = d[0] * k, d[1] * k, d[2] * k
    return PoseKeys(list(range(first_frame, first_frame + F)), loc, quats)
