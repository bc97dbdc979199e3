"""Iterating in Maya, through the recorder (tests/maya_fake) and a real server: the generated layer under the
artist's layers (hand keys survive re-runs and add to it), Bake, Retime from bookmarks (and an impossible
bookmark), the live path (scriptJob callback -> debounce -> executeDeferred flush -> worker -> deferred apply),
facing per row and at the end, and a dead server changing nothing.
"""

from __future__ import annotations

import copy
import math
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT / "clients" / "maya", ROOT / "tests" / "maya_fake", ROOT / "tests", ROOT / "service"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from maya import cmds  # noqa: E402  (the recorder)

from maya_fake.anim_layers import layer_curves  # noqa: E402
from pfnn_locomotion.client.skeleton import SkeletonDef  # noqa: E402
from pfnn_maya import iterate, keys, live, scene_read, ui, workflow  # noqa: E402
from pfnn_maya.errors import UserError  # noqa: E402
from pfnn_maya.settings import Settings, listed_row  # noqa: E402
from server_fixtures import running_server  # noqa: E402,F401  (the session's real server)
from test_maya_client import _setup, _state, scene  # noqa: E402,F401  (scene: a fixture)
from test_maya_errors import _free_port  # noqa: E402

STRAIGHT = [(0.0, 0.0, 0.0), (0.0, 0.0, 300.0), (0.0, 0.0, 600.0)]


def _hips_y(scene, frame):
    scene.current_time = float(frame)
    return cmds.getAttr("Hips.translateY")


def _polish_layer(offset_cm, frame):
    """The artist's additive layer with a hand key on the hips' height."""
    layer = cmds.animLayer("Polish")
    cmds.animLayer(layer, edit=True, attribute="Hips.translateY")
    cmds.setKeyframe("Hips.translateY", animLayer=layer, time=frame, value=offset_cm)
    return layer


def test_the_generated_layer_sits_under_a_hand_key_layer_that_survives_a_rerun(scene, running_server):
    settings, _ = _setup(running_server)
    first = workflow.generate(settings)
    assert first.layer == keys.layer_name("|Hips") == "PFNN_Hips"
    assert len(layer_curves(first.layer)) == 96 and cmds.animLayer(first.layer, query=True, override=True)
    frame = first.first_frame + 20
    generated = _hips_y(scene, frame)
    polish = _polish_layer(5.0, frame)
    assert cmds.animLayer("BaseAnimation", query=True, children=True) == [first.layer, polish]
    assert _hips_y(scene, frame) == pytest.approx(generated + 5.0)  # generated + the artist's offset
    hand = copy.deepcopy(layer_curves(polish))
    settings.gait_rows = ["jog 0"]
    second = workflow.generate(settings)  # a re-run replaces the generated layer only
    assert second.layer == first.layer and second.frames < first.frames
    assert layer_curves(polish) == hand
    assert cmds.animLayer("BaseAnimation", query=True, children=True) == [first.layer, polish]
    regenerated = layer_curves(second.layer)["Hips.translateY"]
    assert _hips_y(scene, frame) == pytest.approx(scene.evaluate(regenerated, frame) + 5.0)
    rerun = [c for c in scene.calls_named("setKeyframe") if c.kwargs["animLayer"] == first.layer][-96:]
    assert len({c.chunk for c in rerun}) == 1 and None not in {c.chunk for c in rerun}  # in the re-run's chunk
    cmds.undo()
    assert _hips_y(scene, frame) == pytest.approx(generated + 5.0)


def test_bake_merges_the_layers_into_plain_keys_in_one_undo_step(scene, running_server):
    settings, _ = _setup(running_server)
    outcome = workflow.generate(settings)
    frame = outcome.first_frame + 30
    want = _hips_y(scene, frame) + 5.0
    _polish_layer(5.0, frame)
    text = iterate.bake(settings)
    assert "baked 96 attributes" in text and not scene_read.is_anim_layer(outcome.layer)
    curve = scene.anim_curves()["Hips.translateY"]
    assert curve.type == "animCurveTL" and len(curve.keys) == outcome.frames
    assert cmds.listConnections("Hips.translateY", type="animCurve") == [curve.name]  # plain keys on the base
    assert _hips_y(scene, frame) == pytest.approx(want)
    bake = scene.calls_named("bakeResults")[-1]
    assert bake.kwargs["removeBakedAnimFromLayer"] and bake.kwargs["time"] == (outcome.first_frame, outcome.last_frame)
    cmds.undo()
    assert scene_read.is_anim_layer(outcome.layer) and _hips_y(scene, frame) == pytest.approx(want)
    with pytest.raises(UserError, match="no generated layer"):
        iterate.bake(Settings(character_root="Ghost"))


def _bookmark(scene, name):
    return next(n for n in scene.nodes.values() if n.type == "timeSliderBookmark" and n.attrs["name"] == name)


def _arrival_scene(scene, server):
    settings, _ = _setup(server, rows=("walk 0", "jog 300"))
    settings.path_curve = scene.make_curve("straight", STRAIGHT)
    workflow.generate(settings)
    return settings


def test_moving_a_bookmark_retimes_its_segment_within_a_frame(scene, running_server):
    settings = _arrival_scene(scene, running_server)
    mark = _bookmark(scene, "PFNN 1 walk end")
    target = mark.attrs["timeRangeStart"] + 20
    cmds.setAttr(mark.name + ".timeRangeStart", target)
    outcome = iterate.retime(settings)
    assert settings.gait_rows[0] == f"walk 0 arrive={target:g}"
    assert abs(_bookmark(scene, "PFNN 1 walk end").attrs["timeRangeStart"] - target) <= 1
    assert any("arrival" in line for line in outcome.report)
    with pytest.raises(UserError, match="no PFNN timing bookmark was moved"):
        iterate.retime(settings)


def test_an_impossible_bookmark_shows_the_reachable_range_and_changes_nothing(scene, running_server):
    settings = _arrival_scene(scene, running_server)
    mark = _bookmark(scene, "PFNN 1 walk end")
    was = mark.attrs["timeRangeStart"]
    cmds.setAttr(mark.name + ".timeRangeStart", 10 + (was - 10) // 4)
    before, rows, n = _state(), list(settings.gait_rows), len(scene.calls)
    with pytest.raises(UserError, match=r"can be reached between frames \d+ and \d+ .*The scene is unchanged") as err:
        iterate.retime(settings)
    low, high = map(int, str(err.value).split("between frames ")[1].split(" at ")[0].split(" and "))
    assert low < was < high  # the range holds where the walk arrived on its own
    assert scene.calls_named("setKeyframe") == [c for c in scene.calls[:n] if c.name == "setKeyframe"]
    assert _state() == before and settings.gait_rows == rows


def test_a_row_facing_a_locator_sends_its_position_and_the_list_says_so(scene, running_server):
    settings, _ = _setup(running_server, linear="m", up="z")
    scene.add("transform", "look")
    cmds.setAttr("look.translate", 1.0, -2.0, 0.0)  # metres, Z-up: service (100, 200) cm on the ground
    settings.gait_rows = ["walk 0 face=target:look", "walk 50% face=fixed:90"]
    settings.end_facing, settings.end_facing_target = "transform", "look"
    units = scene_read.read_units()
    prepared = workflow.build_request(settings, SkeletonDef.bundled(), None, units, 10.0)
    ch = prepared.request.characters[0]
    assert ch.segments[0].facing == 4 and ch.segments[0].facing_target.x_cm == pytest.approx(100.0)
    assert ch.segments[0].facing_target.z_cm == pytest.approx(200.0)
    assert ch.segments[1].facing == 2 and ch.segments[1].facing_yaw_rad == pytest.approx(math.pi / 2)
    assert ch.end_facing.target.x_cm == pytest.approx(100.0)
    settings.end_facing = "curve end"
    assert (
        workflow.build_request(settings, SkeletonDef.bundled(), None, units, 10.0)
        .request.characters[0]
        .end_facing.HasField("yaw_rad")
    )
    assert listed_row(settings.gait_rows[0]).endswith("# walk from 0, faces look")
    ui.show(settings)
    items = cmds.textScrollList(ui.C["gaits"], query=True, allItems=True)
    assert items[1] == "walk 50% face=fixed:90  # walk from 50%, faces 90 deg"
    assert ui.read_settings().gait_rows == settings.gait_rows
    assert workflow.generate(settings).frames > 30  # the server takes it


def _wait(predicate, timeout=30.0):
    give_up = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < give_up, "timed out"
        time.sleep(0.01)


def test_the_live_path_reanimates_after_a_curve_edit_in_one_undo_step(scene, running_server):
    settings, _ = _setup(running_server)
    workflow.generate(settings)
    ui.show(settings)
    cmds.checkBoxGrp(ui.C["live"], edit=True, value1=True)
    ui.on_live()
    watched = {plug for plug, _ in scene.script_jobs.values()}
    assert "pathShape.controlPoints" in watched and "path.translate" in watched
    updater = ui.LIVE["live"]
    before = list(scene.anim_curves()["Hips.translateX"].keys)
    scene.nodes["pathShape"].cvs[-1] = [-100.0, 0.0, 250.0]  # the artist drags the last CV
    assert scene.fire_attribute_change("pathShape.controlPoints") == 1
    _wait(lambda: scene.deferred)  # the debounce fired: flush queued for the main thread
    assert scene.deferred[0][0].__name__ == "flush"
    n_entries = len(scene.undo_queue)
    scene.run_deferred()  # flush: starts the worker
    job = updater.job
    assert job is not None and job.thread is not None
    job.thread.join(30)
    scene.run_deferred()  # apply
    after = scene.anim_curves()["Hips.translateX"].keys
    assert after != before and len(scene.undo_queue) == n_entries + 1  # one undo step
    assert updater.message.startswith("live: keyed")
    assert updater.flush() is False  # nothing changed since: nothing sent
    cmds.undo()
    assert scene.anim_curves()["Hips.translateX"].keys == before
    cmds.checkBoxGrp(ui.C["live"], edit=True, value1=False)
    ui.on_live()
    assert not scene.script_jobs and ui.LIVE["live"] is None


def test_a_newer_edit_cancels_the_call_in_flight_and_its_result_is_dropped(scene, running_server):
    settings, _ = _setup(running_server)
    updater = live.Live(lambda: settings, lambda fn, *a: fn(*a) if fn.__name__ != "apply" else None)
    assert updater.flush()
    first = updater.job
    settings.gait_rows = ["jog 0"]
    assert updater.flush()
    assert first.cancelled.is_set() and updater.job is not first
    first.thread.join(30)
    updater.job.thread.join(30)
    assert updater.apply(first) is False and scene.anim_curves() == {}  # overtaken: not keyed
    assert updater.apply(updater.job) is True and len(scene.anim_curves()) == 96


def test_a_dead_server_in_a_live_update_changes_nothing(scene, running_server):
    settings, _ = _setup(running_server)
    settings.server = f"127.0.0.1:{_free_port()}"
    updater = live.Live(lambda: settings, lambda fn, *a: None)
    before = _state()
    assert updater.flush()
    updater.job.thread.join(30)
    assert updater.apply(updater.job) is False
    assert "No PFNN server answers" in updater.message and _state() == before


def test_with_live_on_a_dragged_bookmark_retimes_its_row_and_reanimates(scene, running_server):
    settings = _arrival_scene(scene, running_server)
    ui.show(settings)
    cmds.checkBoxGrp(ui.C["live"], edit=True, value1=True)
    ui.on_live()
    mark = _bookmark(scene, "PFNN 1 walk end")
    assert mark.name + ".timeRangeStart" in {plug for plug, _ in scene.script_jobs.values()}
    target = mark.attrs["timeRangeStart"] + 20
    cmds.setAttr(mark.name + ".timeRangeStart", target)  # the artist drags the bookmark
    assert scene.fire_attribute_change(mark.name + ".timeRangeStart") == 1
    _wait(lambda: scene.deferred)  # debounced, then flush queued for the main thread
    scene.run_deferred()  # flush: the row retimed in the window, the worker started
    assert ui.read_settings().gait_rows[0] == f"walk 0 arrive={target:g}"
    updater = ui.LIVE["live"]
    updater.job.thread.join(60)
    scene.run_deferred()  # apply
    assert updater.message.startswith("live: keyed"), updater.message
    moved = _bookmark(scene, "PFNN 1 walk end")
    assert abs(moved.attrs["timeRangeStart"] - target) <= 1
    assert moved.name + ".timeRangeStart" in {plug for plug, _ in scene.script_jobs.values()}  # watched anew
    cmds.checkBoxGrp(ui.C["live"], edit=True, value1=False)
    ui.on_live()
    assert not scene.script_jobs


def test_with_live_on_an_impossible_bookmark_puts_the_bookmark_and_rows_back(scene, running_server):
    settings = _arrival_scene(scene, running_server)
    rows, before = list(settings.gait_rows), _state()
    mark = _bookmark(scene, "PFNN 1 walk end")
    was = mark.attrs["timeRangeStart"]
    cmds.setAttr(mark.name + ".timeRangeStart", 10 + (was - 10) // 4)
    shown: list = []
    updater = live.Live(lambda: settings, lambda fn, *a: None, set_rows=shown.append)
    assert updater.flush() and shown[-1][0].startswith("walk 0 arrive=")
    updater.job.thread.join(60)
    assert updater.apply(updater.job) is False
    assert "can be reached between frames" in updater.message
    assert _bookmark(scene, "PFNN 1 walk end").attrs["timeRangeStart"] == was and shown[-1] == rows
    assert _state() == before
