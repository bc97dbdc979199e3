"""Keying a result in real Blender (layered actions, foreach_set), driven by synthetic CharacterResults."""

from __future__ import annotations

import math
import time

import bpy
import pytest

from pfnn_locomotion.client.skeleton import N_JOINTS, SkeletonDef

from .conftest import installed_module
from .direct_keys import joint_world_positions_blender, pose_bone_world_heads_m, pose_keys_from_result, rig_bones
from .synthetic import character_result
from .test_character import dead_target

TOLERANCE_M = 0.005  # 0.5 cm


@pytest.fixture
def rig(scene, prefs):
    prefs.server = dead_target()
    bpy.ops.pfnn.create_character(with_mesh=False)
    return scene.pfnn.armature


def key(arm, result, first_frame=1):
    scene_read, keys = installed_module("scene_read"), installed_module("keys")
    sk = SkeletonDef.bundled()
    rest_rot, root_head = rig_bones(arm, sk.names)
    o_rot, o_loc, o_scale = scene_read.object_transform(arm)
    plan = pose_keys_from_result(sk, result, rest_rot, root_head, o_rot, o_loc, o_scale, first_frame)
    return keys.apply_keys(arm, sk.names, plan), plan


def channelbag(action):
    return action.layers[0].strips[0].channelbag(action.slots[0])


def max_head_error_m(arm, result, frames, first_frame=1):
    sk = SkeletonDef.bundled()
    worst = 0.0
    for f in frames:
        bpy.context.scene.frame_set(first_frame + f)
        heads = pose_bone_world_heads_m(arm, sk.names, bpy.context.evaluated_depsgraph_get())
        want = joint_world_positions_blender(result, f)
        worst = max(worst, max(math.dist(a, b) for a, b in zip(heads, want)))
    return worst


@pytest.mark.parametrize(
    "location, rotation_z, scale",
    [((0.0, 0.0, 0.0), 0.0, 1.0), ((1.0, 2.0, 0.3), 0.7, 1.0), ((-3.0, 0.5, 0.0), -2.5, 1.25)],
)
def test_keyed_bone_heads_match_the_service_joints_wherever_the_armature_object_is(rig, location, rotation_z, scale):
    rig.location, rig.rotation_euler, rig.scale = location, (0.0, 0.0, rotation_z), (scale,) * 3
    bpy.context.view_layer.update()
    result = character_result(40, seed=7, scale=scale)
    key(rig, result, first_frame=5)
    assert max_head_error_m(rig, result, [0, 1, 13, 27, 39], first_frame=5) < TOLERANCE_M


def test_one_key_per_frame_on_every_channel_and_quaternions_stay_on_one_hemisphere(rig):
    result = character_result(60, seed=2, max_angle_rad=1.4)
    action, keys = key(rig, result, first_frame=10)
    curves = channelbag(action).fcurves
    assert len(curves) == 3 + 4 * N_JOINTS
    assert {len(fc.keyframe_points) for fc in curves} == {60}
    assert {(fc.keyframe_points[0].co.x, fc.keyframe_points[-1].co.x) for fc in curves} == {(10.0, 69.0)}
    assert {kp.interpolation for fc in curves for kp in fc.keyframe_points} == {"LINEAR"}
    for name in SkeletonDef.bundled().names:
        quats = list(
            zip(
                *[
                    channelbag(action)
                    .fcurves.find(f'pose.bones["{name}"].rotation_quaternion', index=c)
                    .keyframe_points
                    for c in range(4)
                ]
            )
        )
        for a, b in zip(quats, quats[1:]):
            assert sum(x.co.y * y.co.y for x, y in zip(a, b)) >= 0.0
    strip = rig.animation_data.nla_tracks["PFNN generated"].strips[0]
    assert strip.action == action and strip.action_slot == action.slots[0]


def test_a_second_result_replaces_the_first_instead_of_stacking(rig):
    first, _ = key(rig, character_result(50, seed=3))
    n_actions = len(bpy.data.actions)
    second, _ = key(rig, character_result(20, seed=4))
    assert second == first and len(bpy.data.actions) == n_actions
    assert len(second.layers) == 1 and len(second.layers[0].strips) == 1 and len(second.slots) == 1
    assert {len(fc.keyframe_points) for fc in channelbag(second).fcurves} == {20}
    assert max_head_error_m(rig, character_result(20, seed=4), [0, 19]) < TOLERANCE_M


def test_an_artists_own_action_stays_on_top_of_the_generated_layer(rig):
    own = bpy.data.actions.new("walk cycle by hand")
    rig.animation_data_create().action = own
    action, _ = key(rig, character_result(5))
    assert action != own and own.name in bpy.data.actions
    assert rig.animation_data.action == own and rig.animation_data.action_blend_type == "COMBINE"
    assert rig.animation_data.nla_tracks["PFNN generated"].strips[0].action == action


def test_keying_1000_frames_takes_under_two_seconds(rig):
    result = character_result(1000, seed=5, max_angle_rad=0.3)
    start = time.perf_counter()
    action, _ = key(rig, result)
    seconds = time.perf_counter() - start
    assert {len(fc.keyframe_points) for fc in channelbag(action).fcurves} == {1000}
    assert seconds < 2.0, f"keying took {seconds:.2f} s"
