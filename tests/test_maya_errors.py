"""The Maya client's failures and its window, against the recorder (tests/maya_fake) and a real server: every
problem says what to do and leaves the scene as it was; the window and menu drive the workflow; the installer
places a self-contained client.
"""

from __future__ import annotations

import socket
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT / "clients" / "maya", ROOT / "tests" / "maya_fake", ROOT / "tests", ROOT / "service"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from maya import cmds  # noqa: E402  (the recorder)

from pfnn_maya import ui, workflow  # noqa: E402
from pfnn_maya.errors import UserError  # noqa: E402
from pfnn_maya.settings import Settings, parse_gait_row  # noqa: E402
from server_fixtures import running_server  # noqa: E402,F401  (the session's real server)
from test_maya_client import _setup, _state, scene  # noqa: E402,F401  (scene: a fixture)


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
    scene.fail_on["setKeyframe"] = 50  # Maya refuses the 50th key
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
    listed = cmds.textScrollList(ui.C["gaits"], query=True, allItems=True)
    assert listed == ["walk 0  # walk from 0", "jog 60%  # jog from 60%"]  # each row and what it does
    assert ui.read_settings().gait_rows == ["walk 0", "jog 60%"]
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
