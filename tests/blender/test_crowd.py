"""The crowd in Blender (issue 18) against a real server: every selected PFNN character on its own curve,
one request, keyed in one undo step, the avoidance report in the panel; a bad segment keys nothing."""

from __future__ import annotations

import math
import types

import bpy
import pytest

from pfnn_locomotion.client.skeleton import SkeletonDef

from .conftest import installed_module
from .direct_keys import pose_bone_world_heads_m
from .test_live import pfnn_actions
from .test_panel import RecordingLayout
from .test_scene_read import curve_object

# three straight paths through the origin, 2.5 m from it each: walking at the same speed they meet there
PATHS = {
    "Ann": [(-2.5, 0.0, 0.0), (2.5, 0.0, 0.0)],
    "Bob": [(0.0, -2.5, 0.0), (0.0, 2.5, 0.0)],
    "Cid": [(-1.77, 1.77, 0.0), (1.77, -1.77, 0.0)],
}


def make_crowd(scene, names=tuple(PATHS)):
    """The characters, each with its own path curve in its own settings, all selected."""
    arms = []
    for name in names:
        assert bpy.ops.pfnn.create_character(with_mesh=False) == {"FINISHED"}
        arm = bpy.context.view_layer.objects.active
        arm.name = name
        arm.pfnn_char.path = curve_object("POLY", PATHS[name], name=f"{name} path")
        arms.append(arm)
    for obj in bpy.data.objects:
        obj.select_set(obj in arms)
    bpy.context.view_layer.objects.active = arms[0]
    scene.frame_set(1)
    return arms


def count_animate_calls(monkeypatch):
    """Count the Animate calls the add-on's connection makes (wrapping the real client's method)."""
    conn = installed_module("settings").current_connection(bpy.context)
    calls = []
    real = conn.client.animate

    def animate(request, *args, **kwargs):
        calls.append(len(request.characters))
        return real(request, *args, **kwargs)

    monkeypatch.setattr(conn.client, "animate", animate)
    return calls


def root_at_end_m(arm):
    heads = pose_bone_world_heads_m(arm, SkeletonDef.bundled().names, bpy.context.evaluated_depsgraph_get())
    return heads[0][:2]


def test_three_crossing_characters_one_press_one_request_one_undo_step(live, monkeypatch):
    arms = make_crowd(live)
    arms[2].pfnn_char.avoid_priority = 5  # Cid keeps its way
    calls = count_animate_calls(monkeypatch)
    bpy.ops.ed.undo_push(message="crowd ready")
    assert bpy.ops.pfnn.animate_crowd("EXEC_DEFAULT", True) == {"FINISHED"}
    assert calls == [3]  # one request with every character
    keys = installed_module("keys")
    assert all(keys.pfnn_action(a) is not None for a in arms) and len(pfnn_actions()) == 3
    # each walked its own path: at the last key it stands near its own curve's end
    for arm in arms:
        action = keys.pfnn_action(arm)
        live.frame_set(int(action.frame_range[1]))
        assert math.dist(root_at_end_m(arm), PATHS[arm.name][1][:2]) < 0.5, arm.name
    lines = live.pfnn_crowd.report_text.split("\n")
    assert lines[0].startswith("Good: 3 characters, avoidance on, no collisions"), lines
    assert {line.split(":")[0] for line in lines[1:4]} == set(PATHS)
    assert any("gave way, arrives" in line for line in lines[1:4])  # someone yielded at the crossing
    cid = next(line for line in lines if line.startswith("Cid:"))
    assert "kept its pace" in cid  # the highest priority
    closest = float(lines[0].split("closest ")[1].split(" cm")[0])
    assert closest >= 60.0  # two radii of 30 cm
    bpy.ops.ed.undo()  # one step takes every character's animation back
    assert not pfnn_actions()
    for name in PATHS:
        arm = bpy.data.objects[name]
        assert arm.animation_data is None or keys.pfnn_action(arm) is None
        assert all(tuple(pb.rotation_quaternion) == (1.0, 0.0, 0.0, 0.0) for pb in arm.pose.bones)


def test_avoidance_off_lets_them_meet_and_the_report_says_so(live):
    make_crowd(live, ("Ann", "Bob"))
    live.pfnn_crowd.avoidance = False
    assert bpy.ops.pfnn.animate_crowd() == {"FINISHED"}
    lines = live.pfnn_crowd.report_text.split("\n")
    assert lines[0].startswith("Check: 2 characters, avoidance off: 1 pair(s) closer than their radii"), lines
    assert any(line.startswith("collision: Ann and Bob closer than their radii on") for line in lines)


def scene_state():
    return (
        {o.name for o in bpy.data.objects},
        {a.name for a in bpy.data.actions},
        bpy.context.scene.pfnn_crowd.report_text,
        [tuple(pb.rotation_quaternion) for o in bpy.data.objects if o.type == "ARMATURE" for pb in o.pose.bones],
    )


def test_an_impossible_arrival_on_one_character_keys_nothing_and_names_it(live):
    arms = make_crowd(live)
    seg = arms[1].pfnn_char.segments.add()  # Bob: walk, and reach the path's end by frame 5
    seg.gait, seg.arrival_frame = "WALK", 5
    before = scene_state()
    with pytest.raises(RuntimeError, match=r"Character 'Bob': the server rejected gait segment 1: arrival_frame"):
        bpy.ops.pfnn.animate_crowd()
    assert scene_state() == before and not pfnn_actions()


def test_a_segment_without_its_target_keys_nothing_and_names_the_character(live):
    arms = make_crowd(live)
    seg = arms[2].pfnn_char.segments.add()
    seg.facing = "TARGET"  # no target object picked
    before = scene_state()
    with pytest.raises(RuntimeError, match=r"character 'Cid': gait segment 1 faces a target: pick the target"):
        bpy.ops.pfnn.animate_crowd()
    assert scene_state() == before and not pfnn_actions()


def test_a_character_without_a_path_is_named(live):
    arms = make_crowd(live, ("Ann", "Bob"))
    arms[1].pfnn_char.path = None
    with pytest.raises(RuntimeError, match="character 'Bob' has no path: make it active and pick its curve"):
        bpy.ops.pfnn.animate_crowd()
    assert not pfnn_actions()


def test_the_panels_character_uses_the_panel_path_alone_or_in_a_crowd(live):
    arms = make_crowd(live, ("Ann", "Bob"))
    ann = arms[0]
    assert live.pfnn.armature == ann  # the first character made is the panel's
    live.pfnn.path, ann.pfnn_char.path = ann.pfnn_char.path, None
    assert installed_module("crowd").source_of(bpy.context, ann) == live.pfnn
    assert bpy.ops.pfnn.animate_crowd() == {"FINISHED"}
    assert len(pfnn_actions()) == 2
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}  # the single-character flow, unchanged
    assert live.pfnn.report_text.startswith(("Good", "Check"))


def test_copy_panel_settings_gives_the_active_character_its_own(live):
    arms = make_crowd(live, ("Ann", "Bob"))
    live.pfnn.path = arms[1].pfnn_char.path
    seg = live.pfnn.segments.add()
    seg.gait, seg.speed_scale = "JOG", 1.2
    bpy.context.view_layer.objects.active = arms[1]
    arms[1].pfnn_char.path = None
    assert bpy.ops.pfnn.crowd_copy_panel() == {"FINISHED"}
    own = arms[1].pfnn_char
    assert own.path == live.pfnn.path and [(s.gait, round(s.speed_scale, 3)) for s in own.segments] == [("JOG", 1.2)]


def test_the_crowd_panel_lists_the_characters_and_draws_the_report(live):
    make_crowd(live, ("Ann", "Bob"))
    assert bpy.ops.pfnn.animate_crowd() == {"FINISHED"}
    log = []
    installed_module("crowd_ui").PFNN_PT_crowd.draw(types.SimpleNamespace(layout=RecordingLayout(log)), bpy.context)
    labels = [text for kind, text in log if kind == "label"]
    assert "2 PFNN character(s) selected, each on its own path" in labels
    assert {"Ann", "Bob", "'Ann' on its own"} <= set(labels)
    assert ("prop", "avoidance") in log and ("prop", "avoid_priority") in log and ("prop", "corridor_cm") in log
    assert ("operator", "pfnn.animate_crowd") in log and ("list", "PFNN_UL_segments") in log
    report = live.pfnn_crowd.report_text.split("\n")
    assert labels[-len(report) :] == report and report[0].startswith("Good: 2 characters, avoidance on")
