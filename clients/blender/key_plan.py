"""What to key on a Blender armature for a retargeted result, in numpy (no bpy): per pose bone a
quaternion relative to its rest, and the hips' pose location. `keys` writes them into the scene.

Blender's pose rule: a pose bone's `rotation_quaternion` is its rotation from rest in its own rest frame
(`rest_local^-1 local`), and its `location` is in its rest axes, in armature units.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ._deps import axes, retarget, retarget_batch, rotations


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
    """`PoseKeys` for the pose bones `frames.names` (hips first), solved by `solver` (`retarget_batch.solve`'s
    arrays or the reference's lists), on an armature object of uniform `object_scale`, keyed from scene frame
    `first_frame` on. Channels are float32 arrays (`foreach_set` copies them as one buffer)."""
    local = np.asarray(frames.local_rotations, np.float64)  # [K, F, 4]
    F = local.shape[1]
    inv = np.array([rotations.quat_conj(solver.rest_local[b]) for b in frames.bones])  # [K, 4]
    quats = retarget_batch.qmul(inv[:, None, :], local)  # [K, F, 4]
    to_bone = np.array(rotations.quat_conj(solver.rig.frames[solver.hips]))
    d = np.asarray(frames.hips_head_cm, np.float64) - np.asarray(solver.rig.heads_cm[solver.hips])
    loc = retarget_batch.qrot(to_bone, d) / (axes.CM_PER_M * object_scale)  # [F, 3]
    return PoseKeys(
        list(range(first_frame, first_frame + F)),
        list(loc.T.astype(np.float32)),
        list(np.moveaxis(quats, 2, 1).astype(np.float32)),
    )
