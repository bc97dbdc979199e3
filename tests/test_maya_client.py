"""The Maya client against a recorder of the Maya API (tests/maya_fake) and a real server process.

Everything behind `maya.cmds` / OpenMaya 2.0 is the real client code; the recorder stores a tiny scene
graph and every call. The FK check rebuilds world positions from the recorded keys with its own Euler
maths (rotate order and joint orient included) and compares them with the service's joint positions.
"""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT / "clients" / "maya", ROOT / "tests" / "maya_fake", ROOT / "tests", ROOT / "service"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from maya import cmds  # noqa: E402  (the recorder)

from maya_fake.anim_layers import layer_curves  # noqa: E402
from maya_fake.scene import LINEAR_CM, SCENE, TIME_FPS  # noqa: E402
from pfnn_locomotion.client import rotations  # noqa: E402
from pfnn_locomotion.client.skeleton import SkeletonDef  # noqa: E402
from pfnn_maya import rig_math, ui, workflow  # noqa: E402
from pfnn_maya.settings import Settings  # noqa: E402
from server_fixtures import running_server  # noqa: E402,F401  (the session's real server)

TOLERANCE_CM = 0.5
PATH_CM = [(0.0, 0.0, 0.0), (0.0, 0.0, 150.0), (100.0, 0.0, 250.0)]  # Maya Y-up world, cm


@pytest.fixture
def scene():
    SCENE.reset()
    yield SCENE
    SCENE.reset()


def _maya_axes(p, up):
    """A Y-up (service-like) cm point into the scene's world axes."""
    x, y, z = p
    return (x, y, z) if up == "y" else (x, -z, y)


def _setup(server, linear="cm", time_unit="film", up="y", rotate_orders=None, rows=("walk 0",)):
    SCENE.units.update(linear=linear, time=time_unit)
    SCENE.up_axis = up
    settings = Settings(server=server.target, gait_rows=list(rows), start_frame=10)
    root = workflow.create_skeleton(settings)
    for name, order in (rotate_orders or {}).items():
        cmds.setAttr(f"{name}.rotateOrder", order)
    settings.path_curve = SCENE.make_curve("path", [_maya_axes(p, up) for p in PATH_CM])
    return settings, root


def _state():
    return copy.deepcopy((SCENE.nodes, SCENE.connections))


def _joint_name(j):
    return SkeletonDef.bundled().names[j]


def _axis(i, a):
    c, s = math.cos(a), math.sin(a)
    m = np.eye(3)
    j, k = [(1, 2), (2, 0), (0, 1)][i]
    m[j, j], m[j, k], m[k, j], m[k, k] = c, -s, s, c
    return m


def _euler(deg, order):
    """Maya Euler (degrees) -> matrix, column vectors: the first axis of `order` applies first."""
    m = np.eye(3)
    for ax in order:
        i = "xyz".index(ax)
        m = _axis(i, math.radians(deg[i])) @ m
    return m


def _keys_by_plug():
    """{"Hips.rotateX": (times, values)} from the recorded addKeys calls and connections."""
    curves = {c.args[0]: (c.args[1], c.args[2]) for c in SCENE.calls_named("MFnAnimCurve.addKeys")}
    return {plug: curves[curve.name] for plug, curve in SCENE.anim_curves().items() if curve.name in curves}


def _fk_from_keys(sk, frame_index):
    """World joint positions (scene units, scene axes) at one keyed frame, from keys + static attributes
    read through cmds (UI units: degrees, scene linear unit)."""
    keys = _keys_by_plug()
    deg_per_rad = 180.0 / math.pi
    lin = LINEAR_CM[SCENE.units["linear"]]
    world = []
    for j, name in enumerate(sk.names):
        t = np.array(cmds.getAttr(f"{name}.translate")[0], float)
        r = [0.0, 0.0, 0.0]
        for k, axis in enumerate("XYZ"):
            if f"{name}.rotate{axis}" in keys:
                r[k] = keys[f"{name}.rotate{axis}"][1][frame_index] * deg_per_rad  # addKeys: radians
            if j == 0:
                t[k] = keys[f"{name}.translate{axis}"][1][frame_index] / lin  # addKeys: cm
        order = rig_math.ROTATE_ORDERS[cmds.getAttr(f"{name}.rotateOrder")]
        jo = _euler(cmds.getAttr(f"{name}.jointOrient")[0], "xyz")
        m = np.eye(4)
        m[:3, :3] = jo @ _euler(r, order)
        m[:3, 3] = t
        world.append(m if j == 0 else world[sk.parents[j]] @ m)
    return np.array([w[:3, 3] for w in world])


def test_euler_round_trip_in_every_rotate_order():
    rng = np.random.default_rng(3)
    for order in rig_math.ROTATE_ORDERS:
        for _ in range(200):
            q = rotations.quat_normalize(tuple(rng.normal(size=4)))
            e = rig_math.euler_from_quat(q, order)
            m = _euler([math.degrees(a) for a in e], order)
            assert np.allclose(m, rotations.quat_to_matrix3(q), atol=1e-9)
            near = rig_math.euler_near(e, (4.0, -4.0, 7.0), order)
            assert np.allclose(_euler([math.degrees(a) for a in near], order), m, atol=1e-9)


def test_create_skeleton_puts_rest_pose_in_joint_orient(scene, running_server):
    scene.units["linear"] = "m"
    sk = SkeletonDef.bundled()
    root = workflow.create_skeleton(Settings(server=running_server.target))
    assert root == "|Hips"
    joints = [n for n in scene.nodes.values() if n.type == "joint"]
    assert len(joints) == 31
    _, rest_cm = sk.rest_global()
    for j, name in enumerate(sk.names):
        assert cmds.getAttr(f"{name}.rotate")[0] == (0.0, 0.0, 0.0)
        got = scene.world_matrix(name)[:3, 3]
        assert np.allclose(got, rest_cm[j], atol=1e-6), name
    # setAttr values are in the scene unit: Hips' translate in metres
    assert cmds.getAttr("Hips.translate")[0][1] == pytest.approx(sk.rest_translation_cm[0][1] / 100.0)
    assert {c.chunk for c in scene.calls_named("createNode")} == {1}


@pytest.mark.parametrize("linear,time_unit,up", [("cm", "film", "y"), ("m", "ntsc", "z")])
def test_keys_rebuild_the_service_motion_by_fk(scene, running_server, linear, time_unit, up):
    orders = {"LeftUpLeg": 4, "RightLeg": 5, "Spine1": 2, "LeftArm": 1, "Hips": 3}
    settings, _ = _setup(running_server, linear, time_unit, up, orders, rows=("walk 0", "jog 40%"))
    outcome = workflow.generate(settings)
    sk = SkeletonDef.bundled()
    result = outcome.result
    fps_scene = TIME_FPS[time_unit]
    assert outcome.fps == int(fps_scene)
    assert outcome.frames == result.frame_count > 30
    lin = LINEAR_CM[linear]
    pos = np.array(result.joint_positions_cm, float).reshape(-1, 31, 3)
    worst = 0.0
    for f in range(0, result.frame_count, 3):
        got = _fk_from_keys(sk, f) * lin
        want = np.array([_maya_axes(p, up) for p in pos[f]])
        worst = max(worst, float(np.abs(got - want).max()))
    print(f"FK from keys vs service joints ({linear}, {time_unit}, {up}-up): worst {worst:.2e} cm")
    assert worst < TOLERANCE_CM, f"FK from the keys is {worst:.3f} cm off the service joints"
    # the character went along the path: the last root is near the path end (ground plane)
    end = np.array(_maya_axes(PATH_CM[-1], up))
    assert np.linalg.norm((pos[-1, 0] - np.array(PATH_CM[-1]))[[0, 2]]) < 40.0, end


def test_generate_keys_right_attributes_on_right_frames_in_one_undo_chunk(scene, running_server):
    settings, _ = _setup(running_server, time_unit="pal")
    before = len(scene.calls)
    outcome = workflow.generate(settings)
    calls = scene.calls[before:]
    adds = [c for c in calls if c.name == "MFnAnimCurve.addKeys"]
    keyed = set(layer_curves(outcome.layer))
    assert {c.name for c in layer_curves(outcome.layer).values()} == {c.args[0] for c in adds}
    sk = SkeletonDef.bundled()
    want = {f"Hips.translate{a}" for a in "XYZ"} | {f"{n}.rotate{a}" for n in sk.names for a in "XYZ"}
    assert keyed == want
    assert outcome.keys == len(want) * outcome.frames
    # frames: start 10, one key per scene frame (output fps = scene fps 25)
    frames = [t.value for t in adds[0].args[1]]
    assert frames == [10.0 + f for f in range(outcome.frames)]
    assert all([t.value for t in c.args[1]] == frames for c in adds)
    # every change ran inside the same single chunk
    changes = [
        c
        for c in calls
        if c.name in ("createNode", "animLayer", "setKeyframe", "setAttr", "delete", "addAttr", "MFnAnimCurve.addKeys")
    ]
    chunks = {c.chunk for c in changes}
    assert len(chunks) == 1 and None not in chunks
    opens = [c for c in calls if c.name == "undoInfo" and c.kwargs.get("openChunk")]
    assert len(opens) == 1
    assert scene.playback["maxTime"] >= frames[-1]


def test_rerun_replaces_the_previous_result_and_undo_steps_back(scene, running_server):
    settings, _ = _setup(running_server)
    first = workflow.generate(settings)
    curves_first = {k: list(v.keys) for k, v in scene.anim_curves().items()}
    settings.gait_rows = ["jog 0"]
    second = workflow.generate(settings)
    curves_second = scene.anim_curves()
    assert len(curves_second) == len(curves_first) == 96  # replaced, not stacked
    assert second.frames < first.frames  # jogging is faster
    assert len([n for n in scene.nodes.values() if n.type.startswith("animCurve")]) == 96
    assert {n.name for n in scene.nodes.values() if n.type == "animLayer"} == {"BaseAnimation", second.layer}
    cmds.undo()
    assert {k: list(v.keys) for k, v in scene.anim_curves().items()} == curves_first
    cmds.undo()
    assert scene.anim_curves() == {} and not [n for n in scene.nodes.values() if n.type.startswith("anim")]
    assert all(cmds.getAttr(f"{n}.rotate")[0] == (0.0, 0.0, 0.0) for n in SkeletonDef.bundled().names)


def test_terrain_mesh_is_sent_in_service_space(scene, running_server):
    """A ramp in a Z-up metre scene reaches the server as service-space cm; the root climbs with it."""
    settings, _ = _setup(running_server, linear="m", up="z")
    # ramp rising 30 cm over 300 cm along service +Z (Maya -Y in a Z-up scene)
    pts = [(-200, 0, -50), (200, 0, -50), (-200, 30, 350), (200, 30, 350)]
    settings.terrain_mesh = scene.make_mesh("ground", [_maya_axes(p, "z") for p in pts], [(0, 2, 1), (1, 2, 3)])
    outcome = workflow.generate(settings)
    root = np.array(outcome.result.root_position_cm, float).reshape(-1, 3)
    z_end = root[-1, 2]
    assert root[-1, 1] == pytest.approx(30 * (z_end + 50) / 400, abs=2.0)
    assert root[-1, 1] > root[0, 1] + 10


def test_generate_shows_the_quality_report_and_places_a_bookmark_per_segment_end(scene, running_server):
    settings, _root = _setup(running_server, rows=("walk 0", "jog 50%"))
    outcome = workflow.generate(settings)
    assert outcome.report and outcome.report[0].startswith(("Good", "Check"))
    assert any(line.startswith("path deviation") for line in outcome.report)
    marks = {n.attrs["name"]: n.attrs["timeRangeStart"] for n in scene.nodes.values() if n.type == "timeSliderBookmark"}
    assert set(marks) == {"PFNN 1 walk end", "PFNN 2 jog end"}
    assert outcome.first_frame < marks["PFNN 1 walk end"] < marks["PFNN 2 jog end"] <= outcome.last_frame
    calls = [c for c in scene.calls if c.name == "createNode" and c.args[0] == "timeSliderBookmark"]
    assert calls and all(c.chunk is not None for c in calls)  # in the result's undo chunk
    workflow.generate(settings)  # a re-run replaces them
    assert sum(1 for n in scene.nodes.values() if n.type == "timeSliderBookmark") == 2
    cmds.undo()
    cmds.undo()
    assert not [n for n in scene.nodes.values() if n.type == "timeSliderBookmark"]


def test_the_window_shows_the_report_after_a_run(scene, running_server):
    settings, root = _setup(running_server)
    ui.show(settings)
    generate = next(v["command"] for v in scene.ui.values() if v.get("label") == "Generate")
    generate()
    lines = cmds.textScrollList(ui.C["report"], query=True, allItems=True)
    assert lines and lines[0].startswith(("Good", "Check"))
    assert cmds.text(ui.C["status"], query=True, label=True).startswith(lines[0])
