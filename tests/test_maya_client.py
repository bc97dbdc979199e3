"""The Maya client against a recorder of the Maya API (tests/maya_fake) and a real server process.

Everything behind `maya.cmds` / OpenMaya 2.0 is the real client code; the recorder stores a tiny scene
graph and every call. The FK check rebuilds world positions from the recorded keys with its own Euler
maths (rotate order and joint orient included) and compares them with the service's joint positions.
"""

from __future__ import annotations

import copy
import math
import socket
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT / "clients" / "maya", ROOT / "tests" / "maya_fake", ROOT / "tests", ROOT / "service"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from maya import cmds  # noqa: E402  (the recorder)

from maya_fake.scene import LINEAR_CM, SCENE, TIME_FPS  # noqa: E402
from pfnn_locomotion.client import rotations  # noqa: E402
from pfnn_locomotion.client.skeleton import SkeletonDef  # noqa: E402
from pfnn_maya import rig_math, ui, workflow  # noqa: E402
from pfnn_maya.errors import UserError  # noqa: E402
from pfnn_maya.settings import Settings, parse_gait_row  # noqa: E402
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


# ----------------------------------------------------------------------------------------- FK, by hand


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
    out = {}
    for dst, src in SCENE.connections.items():
        name = src.split(".")[0]
        if name in curves:
            out[dst] = curves[name]
    return out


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


# ------------------------------------------------------------------------------------------------ tests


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
    keyed = {dst for dst, src in scene.connections.items() if src.split(".")[0] in {c.args[0] for c in adds}}
    sk = SkeletonDef.bundled()
    want = {f"Hips.translate{a}" for a in "XYZ"} | {f"{n}.rotate{a}" for n in sk.names for a in "XYZ"}
    assert keyed == want
    assert outcome.keys == len(want) * outcome.frames
    # frames: start 10, one key per scene frame (output fps = scene fps 25)
    frames = [t.value for t in adds[0].args[1]]
    assert frames == [10.0 + f for f in range(outcome.frames)]
    assert all([t.value for t in c.args[1]] == frames for c in adds)
    # every change ran inside the same single chunk
    changes = [c for c in calls if c.name in ("createNode", "connectAttr", "setAttr", "delete", "MFnAnimCurve.addKeys")]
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
    cmds.undo()
    assert {k: list(v.keys) for k, v in scene.anim_curves().items()} == curves_first
    cmds.undo()
    assert scene.anim_curves() == {}
    assert all(cmds.getAttr(f"{n}.rotate")[0] == (0.0, 0.0, 0.0) for n in SkeletonDef.bundled().names)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _assert_untouched(scene, before, n_calls, keying_started=False):
    assert _state() == before
    if not keying_started:
        assert not any(c.name == "MFnAnimCurve.addKeys" for c in scene.calls[n_calls:])
    assert scene.anim_curves() == {}
    assert scene.progress["active"] is False


def test_server_down_changes_nothing_and_says_what_to_do(scene, running_server):
    settings, _ = _setup(running_server)
    settings.server = f"127.0.0.1:{_free_port()}"
    before, n = _state(), len(scene.calls)
    with pytest.raises(UserError, match="No PFNN server answers at .* start one with 'pfnn-locomotion serve"):
        workflow.generate(settings)
    _assert_untouched(scene, before, n)
    assert not any(c.name == "createNode" for c in scene.calls[n:])


@pytest.mark.parametrize(
    "cvs,message",
    [
        ([(0, 0, 0), (0, 0, 0)], "has no length"),
        ([(0, 0, 0), (0, 300, 0)], "shorter than 1 cm on the ground"),
    ],
)
def test_bad_curve_changes_nothing(scene, running_server, cvs, message):
    settings, _ = _setup(running_server)
    settings.path_curve = scene.make_curve("bad", cvs)
    before, n = _state(), len(scene.calls)
    with pytest.raises(UserError, match=message):
        workflow.generate(settings)
    _assert_untouched(scene, before, n)


def test_missing_curve_and_root_name_the_field(scene, running_server):
    settings, _ = _setup(running_server)
    settings.path_curve = "nope"
    with pytest.raises(UserError, match="'nope' does not exist.*Path curve"):
        workflow.generate(settings)
    settings.path_curve, settings.character_root = "path", "ghost"
    with pytest.raises(UserError, match="character root 'ghost' does not exist"):
        workflow.generate(settings)


@pytest.mark.parametrize(
    "row,message",
    [
        ("run 0", "unknown gait 'run'"),
        ("jog 5000", "past the path's end"),
        ("walk 0 3", "speed 3 is outside 0.5..1.5"),
    ],
)
def test_invalid_segment_changes_nothing(scene, running_server, row, message):
    settings, _ = _setup(running_server, rows=("walk 0", row))
    before, n = _state(), len(scene.calls)
    with pytest.raises(UserError, match=message):
        workflow.generate(settings)
    _assert_untouched(scene, before, n)


def test_server_rejection_is_explained_and_changes_nothing(scene, running_server):
    from server_fixtures import ServerProcess

    settings, _ = _setup(running_server)
    with ServerProcess("--max-frames", "120") as small:
        settings.server = small.target
        before, n = _state(), len(scene.calls)
        # the field from the status details (google.rpc BadRequest), not from the message
        rejected = r"server rejected path curve: needs about .* frames"
        with pytest.raises(UserError, match=rejected):
            workflow.generate(settings)
        _assert_untouched(scene, before, n)


def test_maya_failure_mid_keying_rolls_back(scene, running_server):
    settings, _ = _setup(running_server)
    before, n = _state(), len(scene.calls)
    scene.fail_on["connectAttr"] = 50  # Maya refuses the 50th connection
    with pytest.raises(UserError, match="Maya refused to key the character .* the scene was restored"):
        workflow.generate(settings)
    _assert_untouched(scene, before, n, keying_started=True)
    assert len(scene.calls_named("MFnAnimCurve.addKeys")) >= 40  # it had started keying


def test_cancel_from_the_progress_window_changes_nothing(scene, running_server):
    settings, _ = _setup(running_server)
    before, n = _state(), len(scene.calls)
    scene.progress["cancel_after_edits"] = 3
    with pytest.raises(UserError, match="(?i)cancelled"):
        workflow.generate(settings)
    _assert_untouched(scene, before, n)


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


def test_a_rejected_field_is_named_from_the_status_details_not_from_the_message():
    from pfnn_locomotion.client.remote import RemoteError

    err = RemoteError("INVALID_ARGUMENT", "characters[0].segments[1].end_cm: must not be below start_cm (120)")
    err.field = "characters[0].segments[1].end_cm"  # google.rpc.BadRequest field violation
    assert workflow.explain(err, "host:1") == (
        "The server rejected gait segment 2: end_cm: must not be below start_cm (120). The scene is unchanged"
    )
    err.field = ""  # a server that sends no details
    assert "rejected the scene: characters[0].segments[1].end_cm: must not" in workflow.explain(err, "host:1")
    down = workflow.explain(RemoteError("UNAVAILABLE", "connect failed"), "host:7")
    assert "'pfnn-locomotion serve --port 7'" in down and workflow.SETTINGS_HINT in down


def test_gait_rows_parse_like_the_window_shows_them():
    mark = parse_gait_row("jog 40% 1.2")
    assert (mark.gait, mark.start, mark.percent, mark.speed_scale) == ("jog", 40.0, True, 1.2)
    assert parse_gait_row("stand 300 1 2").stand_seconds == 2.0


def test_window_drives_generate_and_shows_errors(scene, running_server):
    settings, root = _setup(running_server)
    ui.show(Settings(server=running_server.target))
    cmds.textFieldButtonGrp(ui.C["root"], edit=True, text=root)
    cmds.select("path")
    scene.ui["pfnnCurve"]["buttonCommand"]()  # the '<' button takes the selection
    assert cmds.textFieldButtonGrp(ui.C["curve"], query=True, text=True) == "|path"
    cmds.textFieldButtonGrp(ui.C["gait_row"], edit=True, text="jog 60%")
    scene.ui["pfnnGaitRow"]["buttonCommand"]()
    assert cmds.textScrollList(ui.C["gaits"], query=True, allItems=True) == ["walk 0", "jog 60%"]
    generate = next(v["command"] for v in scene.ui.values() if v.get("label") == "Generate")
    generate()
    assert "keyed" in cmds.text(ui.C["status"], query=True, label=True)
    assert len(scene.anim_curves()) == 96
    cmds.textFieldGrp(ui.C["server"], edit=True, text="127.0.0.1")
    generate()
    assert "needs a port" in scene.dialogs[-1]["message"]
    assert len(scene.anim_curves()) == 96  # the earlier result stays


def test_install_places_a_self_contained_client(tmp_path):
    """install.py with a stand-in mayapy: pip is asked for grpcio/protobuf, and the scripts dir alone
    (no repo on the path) imports the client without numpy or the engine."""
    import subprocess

    log = tmp_path / "pip.log"
    mayapy = tmp_path / "mayapy"
    mayapy.write_text(f'#!/bin/sh\necho "$@" >> {log}\n')
    mayapy.chmod(0o755)
    scripts = tmp_path / "scripts"
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "clients" / "maya" / "install.py"),
            "--mayapy",
            str(mayapy),
            "--scripts-dir",
            str(scripts),
        ],
        check=True,
        capture_output=True,
    )
    assert "-m pip install --upgrade grpcio>=1.86" in log.read_text()
    assert "install_menu()" in (scripts / "userSetup.py").read_text()
    probe = (
        "import sys; sys.path.insert(0, sys.argv[1])\n"
        "import pfnn_maya.key_plan, pfnn_maya.settings, pfnn_locomotion.client.remote, pfnn_locomotion\n"
        "from pfnn_locomotion.client.skeleton import SkeletonDef\n"
        "assert pfnn_locomotion.__file__.startswith(sys.argv[1]), pfnn_locomotion.__file__\n"
        "assert len(SkeletonDef.bundled().names) == 31\n"
        "assert 'numpy' not in sys.modules and 'onnxruntime' not in sys.modules\n"
        "sys.path[1:1] = [sys.argv[2], sys.argv[3]]  # now the Maya recorder\n"
        "import pfnn_maya.workflow, pfnn_maya.ui\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k != "PYTHONPATH"}
    subprocess.run(
        [sys.executable, "-c", probe, str(scripts), str(ROOT / "tests" / "maya_fake"), str(ROOT / "tests")],
        check=True,
        env=env,
        cwd=str(tmp_path),
    )


def test_menu_entries_open_the_window_and_refuse_a_second_skeleton(scene, running_server):
    _setup(running_server)
    ui.install_menu()
    items = {v["label"]: v["command"] for v in scene.ui.values() if v["kind"] == "menuItem" and v["parent"] == ui.MENU}
    items["Locomotion..."]()
    assert ui.WINDOW in scene.ui
    n_joints = sum(n.type == "joint" for n in scene.nodes.values())
    items["Create PFNN skeleton"]()
    assert "'Hips' already exists" in scene.dialogs[-1]["message"]
    assert sum(n.type == "joint" for n in scene.nodes.values()) == n_joints == 31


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
