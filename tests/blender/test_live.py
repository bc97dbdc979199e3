"""The whole client against a real server process: create the character, draw a curve, animate."""

from __future__ import annotations

import math
import os
import subprocess
import time

import bpy
import pytest
from google.protobuf import json_format

from pfnn_locomotion.client.request_build import polyline_length
from pfnn_locomotion.client.skeleton import N_JOINTS, SkeletonDef

from .conftest import ROOT, installed_module, server_fixtures
from .direct_keys import pose_bone_world_heads_m
from .test_character import HAS_MESH, dead_target
from .test_keys import TOLERANCE_M, channelbag, max_head_error_m
from .test_scene_read import curve_object


def set_up(scene, points=((0, 0, 0), (1.5, -1.5, 0), (3.0, -1.0, 0)), with_mesh=False):
    assert bpy.ops.pfnn.create_character(with_mesh=with_mesh) == {"FINISHED"}
    scene.pfnn.path = curve_object("BEZIER", list(points))
    scene.frame_set(1)
    return scene.pfnn.armature


def pfnn_actions():
    return [a for a in bpy.data.actions if a.get("pfnn_locomotion")]


def test_animated_bones_sit_on_the_services_joints_at_every_checked_frame(live, server):
    arm = set_up(live, with_mesh=HAS_MESH)
    live.frame_set(11)
    request = installed_module("workflow").prepare_request(bpy.context).request  # what the operator sends
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    with server.client() as client:
        result = client.animate(request).characters[0]
    F = result.frame_count
    assert F > 60 and live.pfnn.result_frames == F and live.pfnn.result_start == 11
    action = installed_module("keys").pfnn_action(arm)
    assert {len(fc.keyframe_points) for fc in channelbag(action).fcurves} == {F}
    assert len(channelbag(action).fcurves) == 3 + 4 * N_JOINTS
    assert max_head_error_m(arm, result, [0, F // 4, F // 2, 3 * F // 4, F - 1], first_frame=11) < TOLERANCE_M
    # and it walked the path: from the curve's start to near its end
    sk = SkeletonDef.bundled()
    heads = pose_bone_world_heads_m(arm, sk.names, bpy.context.evaluated_depsgraph_get())
    assert math.dist(heads[0][:2], (3.0, -1.0)) < 0.5


def test_undo_takes_the_animation_back_in_one_step(live):
    set_up(live)
    bpy.ops.ed.undo_push(message="scene ready")
    # as from a button: the second argument asks for the operator's undo push, as the UI does
    assert bpy.ops.pfnn.animate_along_path("EXEC_DEFAULT", True) == {"FINISHED"}
    assert pfnn_actions() and installed_module("keys").pfnn_action(bpy.data.objects["PFNN Character"]) is not None
    bpy.ops.ed.undo()
    arm = bpy.data.objects["PFNN Character"]
    assert not pfnn_actions()
    assert arm.animation_data is None or installed_module("keys").pfnn_action(arm) is None
    assert "path" in bpy.data.objects  # only the animation went
    assert all(tuple(pb.rotation_quaternion) == (1.0, 0.0, 0.0, 0.0) for pb in arm.pose.bones)
    bpy.ops.ed.redo()
    assert pfnn_actions()


def test_a_second_run_replaces_the_action(live):
    arm = set_up(live)
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    first, first_frames = installed_module("keys").pfnn_action(arm), live.pfnn.result_frames
    live.pfnn.path = curve_object("POLY", [(0, 0, 0), (0.0, -1.0, 0)], name="short path")
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    assert pfnn_actions() == [first] and installed_module("keys").pfnn_action(arm) == first
    second_frames = live.pfnn.result_frames
    assert second_frames < first_frames
    assert {len(fc.keyframe_points) for fc in channelbag(first).fcurves} == {second_frames}


def scene_state():
    return (
        {o.name for o in bpy.data.objects},
        {a.name for a in bpy.data.actions},
        [
            tuple(pb.rotation_quaternion) + tuple(pb.location)
            for o in bpy.data.objects
            if o.type == "ARMATURE"
            for pb in o.pose.bones
        ],
        [(o.name, o.animation_data.action if o.animation_data else None) for o in bpy.data.objects],
    )


def test_a_dead_server_leaves_the_scene_unchanged_with_a_report_that_says_what_to_do(scene, prefs):
    prefs.server = target = dead_target()
    set_up(scene)
    before = scene_state()
    with pytest.raises(
        RuntimeError,
        match=f"No PFNN server answers at {target}: start one with "
        f"'pfnn-locomotion serve --port {target.split(':')[1]}'",
    ):
        bpy.ops.pfnn.animate_along_path()
    assert scene_state() == before


def test_a_bad_scene_is_reported_before_any_call(live):
    set_up(live)
    live.render.fps, live.render.fps_base = 24000, 1001
    before = scene_state()
    with pytest.raises(RuntimeError, match="23.976 fps is not supported: set the scene to one of 24, 25, 30"):
        bpy.ops.pfnn.animate_along_path()
    live.render.fps, live.render.fps_base = 24, 1.0
    live.pfnn.path = None
    with pytest.raises(RuntimeError, match="pick a path curve"):
        bpy.ops.pfnn.animate_along_path()
    assert scene_state() == before


def test_output_follows_the_scene_frame_rate(live, server):
    set_up(live)
    live.render.fps = 24
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    frames_24 = live.pfnn.result_frames
    live.render.fps = 60
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    assert abs(frames_24 / live.pfnn.result_frames - 24 / 60) < 0.03


def test_terrain_is_uploaded_once_and_walked_on(live):
    arm = set_up(live)
    bpy.ops.mesh.primitive_plane_add(size=12.0, location=(1.5, -1.0, 0.4))
    live.pfnn.terrain = bpy.context.object
    conn = installed_module("settings").current_connection(bpy.context)
    uploads = conn.uploads
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    assert conn.uploads == uploads + 1
    live.frame_set(live.pfnn.result_frames // 2)
    sk = SkeletonDef.bundled()
    heads = pose_bone_world_heads_m(arm, sk.names, bpy.context.evaluated_depsgraph_get())
    feet = min(heads[j][2] for j in (4, 5, 9, 10))
    assert 0.3 < feet < 0.55 and 1.1 < heads[0][2] < 1.6  # on the 0.4 m ground, hips about 0.9 m above it


def test_the_background_job_reports_progress_and_cancels_mid_stream(live):
    set_up(live, points=((0, 0, 0), (4.0, -4.0, 0), (8.0, 0, 0), (12.0, -4.0, 0)))
    session = installed_module("session")
    prepared = installed_module("workflow").prepare_request(bpy.context)
    conn = installed_module("settings").current_connection(bpy.context)

    job = session.AnimateJob(conn, prepared.request).start()
    assert job.wait(120) and job.error is None, job.message()
    assert job.frames_total > 0 and job.fraction == pytest.approx(1.0, abs=0.05)
    assert job.response.characters[0].frame_count > 0

    job = session.AnimateJob(conn, prepared.request).start()
    give_up = time.monotonic() + 60
    while job.frames_done == 0 and not job.done and time.monotonic() < give_up:
        time.sleep(0.005)
    job.cancel()
    assert job.wait(60)
    if job.error is None:
        pytest.skip("the server finished before the cancel reached it")
    assert job.error.code == "CANCELLED" and job.message() == "Cancelled. The scene is unchanged"


@pytest.mark.skipif(not os.environ.get("PFNN_SERVER_PYTHON"), reason="needs the main environment (PFNN_SERVER_PYTHON)")
def test_the_engines_bvh_imports_with_blenders_importer_and_matches_the_keyed_character(live, tmp_path):
    arm = set_up(live)
    live.render.fps = 30
    request = installed_module("workflow").prepare_request(bpy.context).request
    request_json, bvh = tmp_path / "request.json", tmp_path / "anim.bvh"
    request_json.write_text(json_format.MessageToJson(request))
    subprocess.run(
        [os.environ["PFNN_SERVER_PYTHON"], "-m", "pfnn_locomotion", "animate", str(request_json), "--out", str(bvh)],
        env=server_fixtures.server_env(),
        cwd=str(ROOT),
        check=True,
        timeout=300,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    frames = live.pfnn.result_frames

    before = set(bpy.data.objects)
    # BVH is Y up in centimetres: the importer's default axes (-Z forward, Y up) and 1/100 give Blender's space
    assert bpy.ops.import_anim.bvh(
        filepath=str(bvh),
        global_scale=0.01,
        frame_start=1,
        use_fps_scale=False,
        update_scene_fps=False,
        update_scene_duration=False,
        rotate_mode="NATIVE",
        axis_forward="-Z",
        axis_up="Y",
    ) == {"FINISHED"}
    (imported,) = set(bpy.data.objects) - before
    assert imported.type == "ARMATURE"
    action = imported.animation_data.action
    assert int(action.frame_range[1]) == frames  # the same number of frames, starting at 1
    names = SkeletonDef.bundled().names
    worst, hips = 0.0, []
    for f in (1, frames // 3, 2 * frames // 3, frames):
        live.frame_set(f)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        ours = pose_bone_world_heads_m(arm, names, depsgraph)
        theirs = pose_bone_world_heads_m(imported, names, depsgraph)
        worst = max(worst, max(math.dist(a, b) for a, b in zip(ours, theirs)))
        hips.append(theirs[0])
    assert worst < TOLERANCE_M
    assert math.dist(hips[0], hips[-1]) > 2.0  # the imported motion walks the 3 m path


def test_gait_segments_from_the_panel_reach_the_server_and_the_estimate_is_close(live):
    set_up(live, points=((0, 0, 0), (3.0, -3.0, 0), (6.0, 0, 0)))
    live.render.fps = 30
    assert bpy.ops.pfnn.check_server() == {"FINISHED"}  # the panel's estimate then uses the server's speeds
    bpy.ops.pfnn.segment_add()
    bpy.ops.pfnn.segment_add()
    jog = live.pfnn.segments[1]
    jog.gait, jog.start_unit, jog.start_percent, jog.speed_scale = "JOG", "PERCENT", 50.0, 1.2
    request = installed_module("workflow").prepare_request(bpy.context).request
    segs = request.characters[0].segments
    length = polyline_length(list(request.characters[0].path_xz_cm))
    assert [(s.gait, round(s.start_cm, 3), round(s.end_cm, 3)) for s in segs] == [
        (2, 0.0, round(length / 2, 3)),
        (3, round(length / 2, 3), round(length, 3)),
    ]
    assert segs[1].speed_scale == pytest.approx(1.2)
    estimate, _, tolerance = installed_module("ui").expected_frames(bpy.context)
    assert tolerance is None  # the segments changed since the server planned: a local guess, shown as such
    assert bpy.ops.pfnn.check_server() == {"FINISHED"}
    estimate, _, tolerance = installed_module("ui").expected_frames(bpy.context)
    assert tolerance is not None
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    frames = live.pfnn.result_frames
    assert abs(estimate - frames) < 0.2 * frames
    live.pfnn.segments.clear()
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}
    assert live.pfnn.result_frames > frames  # walking all the way takes longer than jogging half of it


def test_starting_from_the_current_pose_sends_it(live):
    arm = set_up(live)
    live.pfnn.use_current_pose = True
    request = installed_module("workflow").prepare_request(bpy.context).request
    pose = list(request.characters[0].joint_positions_cm)
    assert len(pose) == 3 * N_JOINTS
    assert pose[1] == pytest.approx(100 * arm.pose.bones["Hips"].head.z + 100 * arm.location.z, abs=1e-3)
    assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}


def test_a_wrong_token_is_reported_and_the_scene_is_unchanged(scene, prefs, tmp_path):
    token_file = tmp_path / "token"
    token_file.write_text("the-right-token\n")
    with server_fixtures.ServerProcess("--token-file", str(token_file), token="the-right-token") as secured:
        prefs.server, prefs.token = secured.target, "a-wrong-token"
        set_up(scene)
        before = scene_state()
        with pytest.raises(RuntimeError, match=f"The server at {secured.target} refused the token"):
            bpy.ops.pfnn.animate_along_path()
        assert scene_state() == before
        prefs.token = "the-right-token"
        assert bpy.ops.pfnn.animate_along_path() == {"FINISHED"}


def test_the_modal_loop_waits_on_timers_passes_other_events_and_esc_cancels(live):
    """The event logic of the modal operator (which runs only with a UI event loop) on a real stream."""
    set_up(live, points=((0, 0, 0), (4.0, -4.0, 0), (8.0, 0, 0), (12.0, -4.0, 0)))
    session = installed_module("session")
    prepared = installed_module("workflow").prepare_request(bpy.context)
    job = session.AnimateJob(installed_module("settings").current_connection(bpy.context), prepared.request).start()
    assert session.modal_step(job, "MOUSEMOVE", "NOTHING") == "pass"
    give_up = time.monotonic() + 60
    while job.frames_done == 0 and not job.done and time.monotonic() < give_up:
        assert session.modal_step(job, "TIMER", "NOTHING") == "wait"
        time.sleep(0.005)
    assert session.modal_step(job, "ESC", "PRESS") == "wait"
    while session.modal_step(job, "TIMER", "NOTHING") != "finish":
        assert time.monotonic() < give_up
        time.sleep(0.01)
    if job.error is None:
        pytest.skip("the server finished before the cancel reached it")
    assert job.error.code == "CANCELLED"
    assert pfnn_actions() == []
