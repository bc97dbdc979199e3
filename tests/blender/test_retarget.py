"""An artist's own rig, animated against a real server: two armatures built here from public naming schemes
(a Mixamo-named T-pose rig at 0.9x the network's size, imported the FBX way: Y-up centimetre bones under a
90-degree, 0.01-scale object; a Rigify-named A-pose rig with twist segments, bent elbows and its own
proportions). Their ankles must follow the network's ankles (the service's result for the leg-length scale
the client sends) within 2 cm, bones keep their lengths and quaternion keys never flip."""

from __future__ import annotations

import json
import math

import bpy
import pytest
from mathutils import Matrix, Quaternion, Vector

from pfnn_locomotion.client import retarget
from pfnn_locomotion.client.skeleton import SkeletonDef
from tests.rig_layouts import MIXAMO, RIGIFY, humanoid

from .conftest import installed_module
from .direct_keys import joint_world_positions_blender
from .test_keys import channelbag
from .test_live import scene_state
from .test_scene_read import curve_object

FOOT_TOLERANCE_M = 0.02
IDENTITY_4 = Matrix.Identity(4)  # the default armature matrix (one shared object, as a default argument was)


def build_armature(name, bones, matrix=IDENTITY_4, to_data=lambda p: p, roll=0.0):
    """An armature object made with edit bones; `to_data` maps the Z-up metre layout into its data space."""
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    bpy.context.collection.objects.link(obj)
    obj.matrix_world = matrix
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    made = {}
    for i, (bone_name, parent, head, tail) in enumerate(bones):
        eb = arm.edit_bones.new(bone_name)
        eb.head, eb.tail = Vector(to_data(head)), Vector(to_data(tail))
        eb.roll = roll * (i % 3 - 1)
        if parent:
            eb.parent = made[parent]
        made[bone_name] = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    return obj


def mixamo_rig():
    """Mixamo names, T-pose, 0.9x the network; the FBX importer's layout: Y-up cm bones, object turned
    +90 degrees about X and scaled 0.01."""
    extras = [
        ("mixamorig:HeadTop_End", "head", lambda h: (0, 0, h["mixamorig:Head"][2] + 0.18)),
        ("mixamorig:LeftHandIndex1", "handL", lambda h: (h["mixamorig:LeftHand"][0] + 0.09, 0, 1.3)),
    ]
    bones = humanoid(MIXAMO, 0.9, 0.0, thigh=0.36, shin=0.40, extras=extras)
    matrix = Matrix.LocRotScale(Vector((0, 0, 0)), Quaternion((1, 0, 0), math.radians(90)), Vector((0.01,) * 3))
    return build_armature("Mixamo Rig", bones, matrix, lambda p: (100 * p[0], 100 * p[2], -100 * p[1]))


def rigify_rig(drop=()):
    """Rigify deform names, A-pose (arms 45 degrees down, elbows bent 12 degrees), twist segments, 1.05x,
    bone rolls, standing 1 m to the side of the origin."""
    extras = [("DEF-pelvis.L", "hips", lambda h: (0.05, 0.0, h["DEF-spine"][2]))]
    bones = humanoid(RIGIFY, 1.05, 45.0, thigh=0.45, shin=0.41, elbow_deg=12.0, twist_segments=True, extras=extras)
    bones = [b for b in bones if b[0] not in drop]
    return build_armature("Rigify Rig", bones, Matrix.Translation((1.0, 0.5, 0.0)), roll=0.4)


def rest_lengths(obj):
    return {b.name: b.length for b in obj.data.bones}


def expected_ankles_m(result, frame):
    sk = SkeletonDef.bundled()
    heads = joint_world_positions_blender(result, frame)
    return [heads[sk.names.index(n)] for n in ("LeftFoot", "RightFoot")]


def animate_rig(live, server, obj, points=((0, 0, 0), (1.2, -1.0, 0), (2.2, -1.0, 0))):
    live.pfnn.armature = obj
    live.pfnn.path = curve_object("BEZIER", list(points))
    live.frame_set(1)
    request = installed_module("workflow").prepare_request(bpy.context).request
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    with server.client() as client:
        return request, client.animate(request).characters[0]


def worst_limb_angle_deg(obj, result, frame, joint_map):
    """Largest angle between a rig limb (upper arm, forearm, thigh) and the network's, at one frame."""
    sk = SkeletonDef.bundled()
    net = joint_world_positions_blender(result, frame)
    mw = obj.matrix_world
    worst = 0.0
    for a, b in (
        ("LeftArm", "LeftForeArm"),
        ("LeftForeArm", "LeftHand"),
        ("RightArm", "RightForeArm"),
        ("RightForeArm", "RightHand"),
        ("Spine", "Spine1"),
    ):
        rig_d = mw @ obj.pose.bones[joint_map[b]].head - mw @ obj.pose.bones[joint_map[a]].head
        net_d = Vector(net[sk.names.index(b)]) - Vector(net[sk.names.index(a)])
        worst = max(worst, math.degrees(rig_d.angle(net_d)))
    return worst


def check_rig(live, obj, result, ankle_bones):
    """Worst ankle distance (m) to the network's ankles over every 3rd frame; asserts lengths and that no
    consecutive quaternion keys flip sign (the short way between keys is the intended one). The network's
    own feet may turn fast (up to ~70 degrees per 24 fps frame after its foot IK), so no bound on the step."""
    lengths = rest_lengths(obj)
    worst = 0.0
    for f in range(0, result.frame_count, 3):
        live.frame_set(1 + f)
        want = expected_ankles_m(result, f)
        mw = obj.matrix_world
        for bone, target in zip(ankle_bones, want):
            worst = max(worst, math.dist(mw @ obj.pose.bones[bone].head, target))
        # rest poses matched: the A-pose arms and the rig's own spine point along the network's limbs
        assert worst_limb_angle_deg(obj, result, f, json.loads(obj[retarget.MAP_PROPERTY])["joints"]) < 1.0
        for pb in obj.pose.bones:
            assert (pb.tail - pb.head).length == pytest.approx(lengths[pb.name], rel=1e-4), pb.name
    quats = {}
    for fc in channelbag(installed_module("keys").pfnn_action(obj)).fcurves:
        if fc.data_path.endswith("rotation_quaternion"):
            values = [0.0] * (2 * len(fc.keyframe_points))
            fc.keyframe_points.foreach_get("co", values)
            quats.setdefault(fc.data_path, [None] * 4)[fc.array_index] = values[1::2]
    assert quats
    for path, comps in quats.items():
        series = list(zip(*comps))
        for a, b in zip(series, series[1:]):
            dot = sum(x * y for x, y in zip(a, b))
            assert dot > 0.0, f"{path}: consecutive quaternion keys flip sign ({dot:.3f})"
    return worst


def test_auto_detection_picks_the_rigs_preset(scene):
    names = SkeletonDef.bundled().names
    mix, rig = mixamo_rig(), rigify_rig()
    assert retarget.detect_preset(names, [b.name for b in mix.data.bones]).preset == "mixamo"
    assert retarget.detect_preset(names, [b.name for b in rig.data.bones]).preset == "rigify"
    bpy.ops.pfnn.create_character(with_mesh=False)
    pfnn = bpy.context.scene.pfnn.armature
    assert retarget.detect_preset(names, [b.name for b in pfnn.data.bones]).preset == "pfnn"


@pytest.mark.parametrize(
    "make,ankles,preset",
    [
        (mixamo_rig, ("mixamorig:LeftFoot", "mixamorig:RightFoot"), "mixamo"),
        (rigify_rig, ("DEF-foot.L", "DEF-foot.R"), "rigify"),
    ],
)
def test_an_artists_rig_walks_with_its_feet_on_the_networks_scaled_ankles(live, server, make, ankles, preset):
    obj = make()
    request, result = animate_rig(live, server, obj)
    scale = request.characters[0].scale
    assert scale == pytest.approx({"mixamo": 0.76 / 0.8268, "rigify": 0.86 / 0.8268}[preset], rel=0.01)
    stored = json.loads(obj[retarget.MAP_PROPERTY])
    assert stored["preset"] == preset and stored["joints"]["LeftFoot"] == ankles[0]
    worst = check_rig(live, obj, result, ankles)
    print(f"{preset}: scale {scale:.3f}, {result.frame_count} frames, worst ankle error {100 * worst:.2f} cm")
    assert worst < FOOT_TOLERANCE_M
    # it walked the path: the hips end near the path's end
    live.frame_set(result.frame_count)
    hips = obj.matrix_world @ obj.pose.bones[stored["joints"]["Hips"]].head
    assert math.dist(hips[:2], (2.2, -1.0)) < 0.5


def test_a_rig_missing_a_leg_bone_is_refused_by_name_and_the_scene_is_unchanged(live):
    obj = rigify_rig(drop=("DEF-shin.L", "DEF-shin.L.001", "DEF-foot.L", "DEF-toe.L"))
    live.pfnn.armature = obj
    live.pfnn.path = curve_object("POLY", [(0, 0, 0), (0, -2.0, 0)])
    before = scene_state()
    with pytest.raises(RuntimeError, match=r"has no bone 'DEF-shin.L' \(LeftLeg\), 'DEF-foot.L' \(LeftFoot\)"):
        bpy.ops.pfnn.animate_along_path()
    assert scene_state() == before and retarget.MAP_PROPERTY not in obj


def test_the_panel_preset_and_an_edited_map_are_saved_on_the_armature(live):
    obj = mixamo_rig()
    s = live.pfnn
    s.armature = obj
    assert bpy.ops.pfnn.detect_rig_map() == {"FINISHED"}
    assert json.loads(obj[retarget.MAP_PROPERTY])["preset"] == "mixamo"
    rows = {r.joint: r for r in s.map_rows}
    assert rows["LeftLeg"].bone == "mixamorig:LeftLeg" and rows["LeftLeg"].required
    assert rows["LHipJoint"].bone == "" and not rows["LHipJoint"].required
    assert "0 of" not in installed_module("ui").map_summary(s)
    rows["LeftToeBase"].bone = ""  # the artist unmaps the toe
    stored = json.loads(obj[retarget.MAP_PROPERTY])
    assert stored["preset"] == "custom" and "LeftToeBase" not in stored["joints"]
    s.rig_preset = "UNREAL"  # a preset the rig does not fit: no map saved
    assert retarget.MAP_PROPERTY not in obj and len(s.map_rows) == 0
    s.rig_preset = "MIXAMO"
    assert json.loads(obj[retarget.MAP_PROPERTY])["joints"]["LeftToeBase"] == "mixamorig:LeftToeBase"
