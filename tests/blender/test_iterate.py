"""Issue 16 and 15's DCC controls in real Blender against a real server: live updates, the generated layer
under hand keys, bake, timing markers, the quality report, the server's estimate, the demo character from the
server, and a facing target."""

from __future__ import annotations

import math
import types

import bpy
import pytest

from .conftest import installed_module
from .test_live import set_up
from .test_scene_read import curve_object


def generated_fcurve(arm, data_path, index):
    keys = installed_module("keys")
    action = keys.pfnn_action(arm)
    bag = action.layers[0].strips[0].channelbag(action.slots[0])
    return bag.fcurves.find(data_path, index=index)


HIPS_LOC = 'pose.bones["Hips"].location'


def test_moving_a_curve_point_re_animates_through_the_live_path_in_one_undo_step(live):
    live_mod = installed_module("live")
    arm = set_up(live)
    s = live.pfnn
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    first_frames = s.result_frames
    s.live = True
    bpy.ops.ed.undo_push(message="before the edit")
    live_mod.STATE["applied_key"] = ""
    # the edit: the curve's end moves 1 m further; the handler notes it (as the depsgraph would call it)
    s.path.data.splines[0].bezier_points[-1].co.x += 1.0
    s.path.data.update_tag()
    bpy.context.view_layer.update()  # Blender calls the handler here when it runs depsgraph handlers
    if not live_mod.STATE["debounce"].pending:  # headless: the update as the depsgraph reports it
        update = types.SimpleNamespace(id=s.path.data)
        live_mod.on_depsgraph_update(live, types.SimpleNamespace(updates=[update]))
    assert live_mod.STATE["debounce"].pending  # noted, not yet sent: debounced
    assert not live_mod.STATE["debounce"].due()  # within 150 ms of the edit
    assert live_mod.flush(bpy.context)
    job = live_mod.STATE["job"]
    assert job.wait(120)
    assert live_mod.apply_done(bpy.context) is True
    assert s.result_frames > first_frames
    # nothing new: the same request is not sent again
    assert live_mod.flush(bpy.context) is False
    bpy.ops.ed.undo()  # one step takes the live update back
    arm = bpy.data.objects["PFNN Character"]
    assert bpy.context.scene.pfnn.result_frames == first_frames
    assert len(generated_fcurve(arm, HIPS_LOC, 0).keyframe_points) == first_frames
    bpy.context.scene.pfnn.live = False


def test_a_newer_edit_cancels_the_call_in_flight(live):
    live_mod = installed_module("live")
    set_up(live)
    live.pfnn.live = True
    live_mod.STATE["applied_key"] = ""
    assert live_mod.flush(bpy.context)
    old = live_mod.STATE["job"]
    live.pfnn.path.data.splines[0].bezier_points[-1].co.x += 0.5
    bpy.context.view_layer.update()
    assert live_mod.flush(bpy.context)
    assert old._cancel.is_set() and live_mod.STATE["job"] is not old
    assert live_mod.STATE["job"].wait(120) and live_mod.apply_done(bpy.context) is True
    live.pfnn.live = False


def test_a_hand_key_on_the_artists_layer_survives_a_re_run_and_adds_to_the_generated_motion(live):
    arm = set_up(live)
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    ad = arm.animation_data
    assert ad.nla_tracks.get("PFNN generated") is not None and ad.action_blend_type == "COMBINE"
    # the artist's layer: a hips offset of 10 cm up, keyed on the active action
    hand = bpy.data.actions.new("hand keys")
    ad.action = hand
    slot = hand.slots.new(id_type="OBJECT", name=arm.name)
    ad.action_slot = slot
    bag = hand.layers.new("hand").strips.new(type="KEYFRAME").channelbag(slot, ensure=True)
    fc = bag.fcurves.new(HIPS_LOC, index=2)
    fc.keyframe_points.insert(1, 0.1)
    live.pfnn.path = curve_object("POLY", [(0, 0, 0), (0.0, -2.0, 0)], name="other path")
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}  # the re-run
    assert ad.action == hand and len(bag.fcurves) == 1  # the hand key is still there
    frame = 30
    generated = generated_fcurve(arm, HIPS_LOC, 2).evaluate(frame)
    live.frame_set(frame)
    assert arm.pose.bones["Hips"].location[2] == pytest.approx(generated + 0.1, abs=1e-5)
    # Bake merges both into plain keys
    assert bpy.ops.pfnn.bake() == {"FINISHED"}
    assert ad.nla_tracks.get("PFNN generated") is None and ad.action_blend_type == "REPLACE"
    baked = ad.action
    assert baked is not hand and hand.use_fake_user
    bag = baked.layers[0].strips[0].channelbag(ad.action_slot)
    assert bag.fcurves.find(HIPS_LOC, index=2).evaluate(frame) == pytest.approx(generated + 0.1, abs=1e-5)


def _arrival_scene(live):
    arm = set_up(live, points=((0, 0, 0), (0.0, -3.0, 0), (0.0, -6.0, 0)))
    s = live.pfnn
    bpy.ops.pfnn.segment_add()
    s.segments[0].gait = "WALK"
    bpy.ops.pfnn.segment_add()
    s.segments[1].gait = "JOG"
    s.segments[1].start_m = 3.0
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    return arm


def test_moving_a_timing_marker_moves_the_arrival_within_a_frame(live):
    _arrival_scene(live)
    marker = live.timeline_markers["PFNN 1 walk end"]
    assert "PFNN 2 jog end" in live.timeline_markers
    target = marker.frame + 20
    marker.frame = target
    assert bpy.ops.pfnn.retime_from_markers() == {"FINISHED"}
    assert live.pfnn.segments[0].arrival_frame == target
    # the new marker sits where the root really crossed; the report measured the same arrival
    assert abs(live.timeline_markers["PFNN 1 walk end"].frame - target) <= 1
    assert "segment 1 arrival: asked frame" in live.pfnn.report_text


def test_an_impossible_marker_shows_the_reachable_range_and_leaves_the_scene_unchanged(live):
    arm = _arrival_scene(live)
    before = [p.co[1] for p in generated_fcurve(arm, HIPS_LOC, 0).keyframe_points]
    marker = live.timeline_markers["PFNN 1 walk end"]
    was = marker.frame
    marker.frame = was // 4
    with pytest.raises(RuntimeError, match="can be reached between frames [0-9]+ and [0-9]+"):
        bpy.ops.pfnn.retime_from_markers()  # the operator's error report
    assert live.timeline_markers["PFNN 1 walk end"].frame == was and live.pfnn.segments[0].arrival_frame == 0
    assert [p.co[1] for p in generated_fcurve(arm, HIPS_LOC, 0).keyframe_points] == before


def test_with_live_on_moving_a_marker_re_animates_and_moves_the_arrival_within_a_frame(live):
    live_mod = installed_module("live")
    _arrival_scene(live)
    marker = live.timeline_markers["PFNN 1 walk end"]
    target = marker.frame + 20
    marker.frame = target
    assert live_mod.check_markers(bpy.context) is False  # Live off: only Retime on the next press
    assert live.pfnn.segments[0].arrival_frame == 0
    live.pfnn.live = True
    assert live_mod.check_markers(bpy.context)  # what the marker timer calls (headless runs no timers)
    assert live.pfnn.segments[0].arrival_frame == target
    assert live_mod.check_markers(bpy.context) is False  # noted: not sent twice
    assert live_mod.STATE["job"].wait(120) and live_mod.apply_done(bpy.context) is True, live_mod.STATE["message"]
    assert abs(live.timeline_markers["PFNN 1 walk end"].frame - target) <= 1
    assert "segment 1 arrival: asked frame" in live.pfnn.report_text and not live.pfnn.live_message
    live.pfnn.live = False


def test_with_live_on_an_impossible_marker_shows_the_range_and_leaves_the_scene_unchanged(live):
    live_mod = installed_module("live")
    arm = _arrival_scene(live)
    before = [p.co[1] for p in generated_fcurve(arm, HIPS_LOC, 0).keyframe_points]
    marker = live.timeline_markers["PFNN 1 walk end"]
    was = marker.frame
    marker.frame = was // 4
    live.pfnn.live = True
    assert live_mod.check_markers(bpy.context)
    assert live_mod.STATE["job"].wait(120) and live_mod.apply_done(bpy.context) is False
    assert "can be reached between frames" in live.pfnn.live_message
    assert live.timeline_markers["PFNN 1 walk end"].frame == was and live.pfnn.segments[0].arrival_frame == 0
    assert [p.co[1] for p in generated_fcurve(arm, HIPS_LOC, 0).keyframe_points] == before
    assert live_mod.check_markers(bpy.context) is False  # put back where it was placed: nothing moved
    live.pfnn.live = False


def test_the_quality_report_and_the_servers_estimate_are_shown(live):
    set_up(live)
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    s = live.pfnn
    lines = s.report_text.split("\n")
    assert lines[0].startswith(("Good", "Check")) and "path deviation" in lines[1]
    frames, _length, tolerance = installed_module("ui").expected_frames(bpy.context)
    assert tolerance is not None and tolerance <= 2  # the server's plan, for this very request
    assert abs(frames - s.result_frames) <= tolerance


def test_the_demo_character_is_created_from_the_server_with_no_folder_set(live, prefs, monkeypatch):
    prefs.mesh_dir = ""
    monkeypatch.delenv("PFNN_WEIGHTS", raising=False)
    assert installed_module("settings").mesh_dir(bpy.context) is None
    assert bpy.ops.pfnn.create_character(with_mesh=True) == {"FINISHED"}
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    assert len(meshes) == 1 and len(meshes[0].data.vertices) > 1000
    assert len(meshes[0].vertex_groups) > 20 and meshes[0].parent == live.pfnn.armature


def test_a_segment_facing_a_target_object_keys_a_character_that_faces_it(live):
    arm = set_up(live, points=((-2.0, 0, 0), (2.0, 0, 0)))
    target = bpy.data.objects.new("look here", None)
    target.location = (0.0, -4.0, 0.0)
    live.collection.objects.link(target)
    s = live.pfnn
    bpy.ops.pfnn.segment_add()
    s.segments[0].facing = "TARGET"
    s.segments[0].facing_target = target
    assert "faces look here" in installed_module("ui").segment_summary(s.segments[0])
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    scene_read = installed_module("scene_read")
    names = [b.name for b in arm.pose.bones]
    tx, tz = scene_read.ground_point_cm(target)
    errors = []
    for frame in range(1 + s.result_frames // 4, 1 + 3 * s.result_frames // 4, 10):
        live.frame_set(frame)
        flat = scene_read.pose_joint_positions_cm(arm, names, bpy.context.evaluated_depsgraph_get())
        p = {n: flat[3 * i : 3 * i + 3] for i, n in enumerate(names)}
        across = [p["LeftUpLeg"][k] - p["RightUpLeg"][k] + p["LeftArm"][k] - p["RightArm"][k] for k in range(3)]
        fwd_x, fwd_z = -across[2], across[0]  # across x up (0, 1, 0)
        yaw = math.atan2(fwd_x, fwd_z)
        want = math.atan2(tx - p["Hips"][0], tz - p["Hips"][2])
        errors.append(abs((math.degrees(yaw - want) + 180.0) % 360.0 - 180.0))
    assert max(errors) < 20.0, errors
