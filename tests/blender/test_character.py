"""'Create PFNN Character' in real Blender: the armature in the network's rest pose, the skinned demo mesh."""

from __future__ import annotations

import math
import socket

import bpy
import pytest
from mathutils import Quaternion

from pfnn_locomotion.client import axes
from pfnn_locomotion.client.skeleton import SkeletonDef

from .conftest import WEIGHTS

HAS_MESH = (WEIGHTS / "network" / "character_vertices.bin").is_file()


def dead_target() -> str:
    """A loopback port nothing listens on."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"127.0.0.1:{s.getsockname()[1]}"


@pytest.fixture
def offline(scene, prefs):
    prefs.server = dead_target()
    return scene


def world_heads(obj):
    bpy.context.view_layer.update()
    return {pb.name: obj.matrix_world @ pb.head for pb in obj.pose.bones}


def test_character_stands_in_the_rest_pose_at_the_3d_cursor(offline):
    offline.cursor.location = (1.5, -2.0, 0.25)
    assert bpy.ops.pfnn.create_character(with_mesh=False) == {"FINISHED"}
    arm = offline.pfnn.armature
    sk = SkeletonDef.bundled()
    assert arm.type == "ARMATURE" and [b.name for b in arm.data.bones] == list(sk.names)
    assert all(pb.rotation_mode == "QUATERNION" for pb in arm.pose.bones)
    heads = world_heads(arm)
    _, g_pos = sk.rest_global()
    origin = (g_pos[0][0], 0.0, g_pos[0][2])
    for j, name in enumerate(sk.names):
        rel = axes.z_up_from_service(tuple(g_pos[j][k] - origin[k] for k in range(3)), axes.CM_PER_M)
        want = [c + o for c, o in zip(rel, (1.5, -2.0, 0.25))]
        assert math.dist(heads[name], want) < 1e-5, name
        p = sk.parents[j]
        assert (arm.data.bones[name].parent.name if p >= 0 else None) == (sk.names[p] if p >= 0 else None)
    # standing on the cursor, facing -Y (toes ahead of the heels)
    assert abs(min(h.z for h in heads.values()) - 0.25) < 0.05
    assert heads["LeftToeBase"].y < heads["LeftFoot"].y


@pytest.mark.skipif(not HAS_MESH, reason="no PFNN demo mesh")
def test_demo_mesh_is_skinned_and_follows_the_bones(offline):
    assert bpy.ops.pfnn.create_character(with_mesh=True) == {"FINISHED"}
    arm = offline.pfnn.armature
    meshes = [o for o in arm.children if o.type == "MESH"]
    assert len(meshes) == 1
    body = meshes[0]
    assert len(body.data.vertices) == 11200 and len(body.data.polygons) == 66918 // 3
    assert body.modifiers[0].type == "ARMATURE" and body.modifiers[0].object == arm
    assert {g.name for g in body.vertex_groups} <= set(arm.data.bones.keys())

    def evaluated_co():
        depsgraph = bpy.context.evaluated_depsgraph_get()
        ev = body.evaluated_get(depsgraph)
        m = ev.to_mesh()
        co = [ev.matrix_world @ v.co for v in m.vertices]
        ev.to_mesh_clear()
        return co

    rest = evaluated_co()
    # at rest the skin deforms nothing
    assert max((a - body.matrix_world @ v.co).length for a, v in zip(rest[::97], list(body.data.vertices)[::97])) < 1e-5
    # the lowest vertex (a foot) rises when the left thigh swings forward by 60 degrees
    foot = min(range(len(rest)), key=lambda i: rest[i].z if rest[i].x > 0 else 1e9)
    thigh = arm.pose.bones["LeftUpLeg"]
    thigh.rotation_quaternion = Quaternion((1.0, 0.0, 0.0), math.radians(60.0)) @ thigh.rotation_quaternion
    posed = evaluated_co()
    assert posed[foot].z - rest[foot].z > 0.15
    head = max(range(len(rest)), key=lambda i: rest[i].z)
    assert (posed[head] - rest[head]).length < 1e-5  # the head is not skinned to the leg


def test_without_the_mesh_files_the_armature_is_made_and_the_report_says_where_to_point(
    offline, prefs, monkeypatch, tmp_path, capfd
):
    prefs.mesh_dir = str(tmp_path)
    monkeypatch.setenv("PFNN_WEIGHTS", str(tmp_path))
    assert bpy.ops.pfnn.create_character(with_mesh=True) == {"FINISHED"}
    arm = offline.pfnn.armature
    assert arm is not None and not [o for o in arm.children if o.type == "MESH"]
    assert "demo mesh not found: set its folder in Preferences > Add-ons > PFNN Locomotion" in capfd.readouterr().out
