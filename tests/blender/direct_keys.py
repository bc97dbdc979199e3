"""Test-only keying of the PFNN armature straight from a CharacterResult, without the retargeting: an
independent route the keying tests and bench_blender check the add-on's key writer (`keys`) with, and the
Blender-space reads of a result and of a posed armature that the tests compare."""

from __future__ import annotations

from pfnn_locomotion.client import axes
from pfnn_locomotion.client.rotations import IDENTITY, make_continuous, quat_conj, quat_mul, quat_rotate
from pfnn_locomotion.client.skeleton import N_JOINTS, SkeletonDef

from .conftest import installed_module


def rig_bones(armature_obj, names):
    """Per network joint the bone's armature-space rest rotation `(w,x,y,z)` (`bone.matrix_local`), and the
    root bone's rest head in armature space (metres)."""
    bones = armature_obj.data.bones
    rotations = [tuple(bones[n].matrix_local.to_quaternion()) for n in names]
    return rotations, tuple(bones[names[0]].head_local)


def pose_keys_from_result(
    sk: SkeletonDef,
    result,
    bone_rest_rotations,
    root_rest_head_m,
    object_rotation=IDENTITY,
    object_location_m=(0.0, 0.0, 0.0),
    object_scale=1.0,
    first_frame=1,
):
    """The add-on's `key_plan.PoseKeys` reproducing a `CharacterResult` on a rig in the network's rest pose.

    `bone_rest_rotations`: [31] (w,x,y,z) rest orientation of each rig bone in armature space;
    `root_rest_head_m`: the root bone's rest head in armature space; `object_*`: the armature object's
    world transform (uniform scale). With C the service -> Blender axes, G global rotations, G0 rest,
    R bone rest frames and O the object's rotation, `basis_j = A_j L_j B_j` with
    `A_j = R_j^-1 [O^-1 for the root] C G0_p` and `B_j = G0_j^-1 C^-1 R_j`.
    """
    c, c_inv = axes.Q_Z_UP_FROM_SERVICE, axes.Q_SERVICE_FROM_Z_UP
    F = int(result.frame_count)
    rot, pos = result.joint_rotations, result.joint_positions_cm
    g0_rot, _ = sk.rest_global()
    o_inv = quat_conj(object_rotation)
    rotations = []
    for j in range(N_JOINTS):
        p = sk.parents[j]
        r_inv = quat_conj(bone_rest_rotations[j])
        a = quat_mul(r_inv, quat_mul(c, g0_rot[p])) if p >= 0 else quat_mul(quat_mul(r_inv, o_inv), c)
        b = quat_mul(quat_mul(quat_conj(g0_rot[j]), c_inv), bone_rest_rotations[j])
        qs = []
        for f in range(F):
            o = 4 * (f * N_JOINTS + j)
            qs.append(quat_mul(quat_mul(a, (rot[o], rot[o + 1], rot[o + 2], rot[o + 3])), b))
        make_continuous(qs)
        rotations.append([[q[k] for q in qs] for k in range(4)])
    r0_inv = quat_conj(bone_rest_rotations[0])
    loc = [[0.0] * F for _ in range(3)]
    for f in range(F):
        o = 3 * f * N_JOINTS
        w = axes.z_up_from_service((pos[o], pos[o + 1], pos[o + 2]), axes.CM_PER_M)
        arm = quat_rotate(o_inv, tuple((w[k] - object_location_m[k]) / object_scale for k in range(3)))
        loc[0][f], loc[1][f], loc[2][f] = quat_rotate(r0_inv, tuple(arm[k] - root_rest_head_m[k] for k in range(3)))
    return installed_module("key_plan").PoseKeys(list(range(first_frame, first_frame + F)), loc, rotations)


def joint_world_positions_blender(result, frame: int):
    """The service's world joint positions of one result frame, in Blender metres: [31] of (x,y,z)."""
    o = 3 * frame * N_JOINTS
    p = result.joint_positions_cm
    return [
        axes.z_up_from_service((p[o + 3 * j], p[o + 3 * j + 1], p[o + 3 * j + 2]), axes.CM_PER_M)
        for j in range(N_JOINTS)
    ]


def pose_bone_world_heads_m(armature_obj, names, depsgraph):
    """World head positions (metres) of the joints' bones in the evaluated pose: [31] of (x, y, z)."""
    evaluated = armature_obj.evaluated_get(depsgraph)
    mw = evaluated.matrix_world
    return [tuple(mw @ evaluated.pose.bones[n].head) for n in names]
