"""The Maya client against Maya's published API stubs, and the recorder held to the same API.

* `tools/maya_typecheck.py` (mypy with types-maya + maya-stubs) passes on the client and fails on a scratch
  copy with a misspelt `cmds` flag;
* every fake `maya.cmds` function takes only flags the stubs give that command, and refuses others;
* the fake's API 2.0 constants are Maya's (maya-stubs was generated from Maya itself);
* an error before any change undoes nothing (an empty chunk is not on the queue: `cmds.undo()` would undo
  the artist's previous action); the `pfnnAddKeys` plug-in command's undoIt/redoIt bring keys back on redo.
"""

from __future__ import annotations

import inspect
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT / "clients" / "maya", ROOT / "tests" / "maya_fake", ROOT / "tests", ROOT / "service", ROOT / "tools"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from maya import cmds  # noqa: E402  (the recorder)
from maya.api import OpenMaya, OpenMayaAnim  # noqa: E402

import maya_typecheck  # noqa: E402
from maya_fake.scene import SCENE  # noqa: E402
from pfnn_maya import keys, workflow  # noqa: E402
from pfnn_maya.errors import UserError  # noqa: E402
from pfnn_maya.settings import Settings  # noqa: E402
from server_fixtures import running_server  # noqa: E402,F401  (the session's real server)


@pytest.fixture
def scene():
    SCENE.reset()
    yield SCENE
    SCENE.reset()


@pytest.fixture(scope="module")
def stub_flags():
    return maya_typecheck.cmds_flags()


def _fake_commands():
    for name, fn in vars(cmds).items():
        if callable(fn) and not name.startswith("_") and inspect.isfunction(fn):
            yield name, fn


def _flags(fn):
    """The flags a fake command takes: its keyword parameters with defaults (positional arguments have none)."""
    params = inspect.signature(fn).parameters.values()
    assert not any(p.kind is p.VAR_KEYWORD for p in params), f"{fn.__name__} swallows any **flags"
    return {p.name for p in params if p.kind is not p.VAR_POSITIONAL and p.default is not p.empty}


# ------------------------------------------------------------------------------------------ the type check


def test_the_maya_type_check_passes_on_the_client():
    done = maya_typecheck.run()
    assert done.returncode == 0, done.stdout + done.stderr
    assert "Success: no issues found" in done.stdout


def test_a_misspelt_flag_in_a_scratch_copy_fails_the_type_check(tmp_path):
    client = tmp_path / "maya"
    shutil.copytree(ROOT / "clients" / "maya", client, ignore=shutil.ignore_patterns("__pycache__"))
    keys_py = client / "pfnn_maya" / "keys.py"
    text = keys_py.read_text()
    assert "openChunk=True, chunkName=name" in text
    keys_py.write_text(text.replace("openChunk=True, chunkName=name", "openChunk=True, chunkNam=name"))
    done = maya_typecheck.run(client)
    assert done.returncode != 0
    assert "keys.py" in done.stdout and "chunkNam" in done.stdout, done.stdout


# --------------------------------------------------------------------------------------- the fake's flags


def test_every_fake_command_takes_only_flags_maya_has(stub_flags):
    names = [name for name, _ in _fake_commands()]
    assert {"undoInfo", "progressWindow", "confirmDialog", "textScrollList", "pluginInfo"} <= set(names)
    for name, fn in _fake_commands():
        assert name in stub_flags, f"maya.cmds has no command '{name}'"
        extra = _flags(fn) - stub_flags[name]
        assert not extra, f"the fake's {name} takes flags Maya's does not: {sorted(extra)}"


@pytest.mark.parametrize(
    "call",
    [
        lambda: cmds.undoInfo(openChunk=True, chunkNam="x"),
        lambda: cmds.progressWindow(title="t", isInterruptible=True),
        lambda: cmds.confirmDialog(title="t", mesage="m"),
        lambda: cmds.textFieldGrp("f", label="a", txt="b"),
        lambda: cmds.playbackOptions(query=True, minTme=True),
        lambda: cmds.currentTime(value=3),
    ],
)
def test_the_fake_refuses_a_misspelt_flag(scene, call):
    with pytest.raises(TypeError, match="unexpected keyword argument"):
        call()


def test_the_fakes_api_constants_are_mayas():
    for module, fake in (("OpenMaya", OpenMaya), ("OpenMayaAnim", OpenMayaAnim)):
        maya = maya_typecheck.api_constants(module)
        for cls_name, cls in vars(fake).items():
            if not inspect.isclass(cls) or cls.__module__ != fake.__name__:
                continue
            for attr, value in vars(cls).items():
                if attr.startswith("k") and isinstance(value, int):
                    assert maya[cls_name].get(attr) == value, (
                        f"{cls_name}.{attr}: {value}, Maya {maya[cls_name].get(attr)}"
                    )
    assert OpenMayaAnim.MFnAnimCurve.kTangentAuto == 11 and OpenMaya.MTime.kFilm == 6
    assert isinstance(inspect.getattr_static(OpenMayaAnim.MFnAnimCurve, "numKeys"), property)
    stub = (maya_typecheck.maya_stubs_dir() / "api" / "OpenMayaAnim.pyi").read_text()
    assert "    numKeys: " in stub and "def numKeys" not in stub  # a property in API 2.0, not a method


# ---------------------------------------------------------------------------------------------- undo, redo


def _translate_x(node="Hips"):
    return cmds.getAttr(f"{node}.translate")[0][0]


def test_an_error_before_any_change_leaves_the_artists_last_action_alone(scene, running_server):
    settings = Settings(server=running_server.target, start_frame=10)
    workflow.create_skeleton(settings)
    settings.path_curve = scene.make_curve("path", [(0, 0, 0), (0, 0, 150), (100, 0, 250)])
    rest_x = _translate_x()
    # the recorder is Maya here: an empty chunk leaves no entry, so an undo after it undoes the entry before
    cmds.setAttr("Hips.translateX", 12.0)
    cmds.undoInfo(openChunk=True, chunkName="empty")
    cmds.undoInfo(closeChunk=True)
    cmds.undo()
    assert _translate_x() == rest_x
    cmds.setAttr("Hips.translateX", 12.0)  # the artist's last action
    n = len(scene.calls)
    scene.fail_on["addAttr"] = 1  # Maya refuses the first change (a referenced or locked root)
    with pytest.raises(UserError, match="Maya refused to key the character"):
        workflow.generate(settings)
    assert not [c for c in scene.calls[n:] if c.name == "undo"]
    assert _translate_x() == 12.0
    cmds.undo()  # the artist's own undo still steps back over their action
    assert _translate_x() == rest_x


def test_undo_then_redo_through_the_key_command_brings_the_keys_back(scene):
    assert keys.load_plugin() and cmds.pluginInfo(keys.PLUGIN, query=True, loaded=True)
    assert scene.commands.keys() == {keys.KEYS_COMMAND}
    curve = cmds.createNode("animCurveTL", name="Hips_translateX")
    assert cmds.pfnnAddKeys(curve, "10 11 12", "0.5 1.5 2.5") == 3
    want = [(10.0, 0.5), (11.0, 1.5), (12.0, 2.5)]
    assert scene.nodes[curve].keys == want
    add = scene.calls_named("MFnAnimCurve.addKeys")[-1]
    assert add.kwargs["change"] and add.kwargs["tangentInType"] == OpenMayaAnim.MFnAnimCurve.kTangentAuto
    cmds.undo()  # the command's undoIt: the change cache takes the keys out
    assert scene.nodes[curve].keys == [] and scene.calls_named("MAnimCurveChange.undoIt")
    cmds.redo()  # its redoIt puts them back
    assert scene.nodes[curve].keys == want and scene.calls_named("MAnimCurveChange.redoIt")
    cmds.undo()
    cmds.undo()  # and the createNode before it
    assert curve not in scene.nodes
    with pytest.raises(ValueError, match="2 frames but 1 values"):
        cmds.pfnnAddKeys(cmds.createNode("animCurveTL"), "1 2", "0.5")
    cmds.unloadPlugin(keys.PLUGIN)
    assert not scene.commands and not cmds.pluginInfo(keys.PLUGIN, query=True, loaded=True)


def _curve_keys(scene):
    return {plug: list(node.keys) for plug, node in scene.anim_curves().items()}


@pytest.mark.parametrize("plugin", [True, False])
def test_redo_after_undo_of_generate(scene, running_server, plugin):
    """With the plug-in loaded a redo brings every key back; without it the curves come back with only the
    key `setKeyframe` made them with, as `addKeys` outside an undoable command is not on Maya's undo queue."""
    if plugin:
        keys.load_plugin()
    settings = Settings(server=running_server.target, start_frame=10)
    workflow.create_skeleton(settings)
    settings.path_curve = scene.make_curve("path", [(0, 0, 0), (0, 0, 150), (100, 0, 250)])
    workflow.generate(settings)
    keyed = _curve_keys(scene)
    assert len(keyed) == 96 and all(keyed.values())
    cmds.undo()
    assert scene.anim_curves() == {}
    cmds.redo()
    again = _curve_keys(scene)
    assert again.keys() == keyed.keys()
    if plugin:
        assert again == keyed
        assert len(scene.calls_named(keys.KEYS_COMMAND)) == 96
    else:
        assert all(len(v) == 1 for v in again.values())


def test_install_copies_the_plugin_and_loads_it_at_start(tmp_path):
    import install

    scripts = tmp_path / "scripts"
    placed = install.copy_modules(scripts)
    assert scripts / install.PLUGIN_FILE in placed and (scripts / install.PLUGIN_FILE).is_file()
    setup = scripts / "userSetup.py"
    setup.write_text("print('mine')\n" + install.USER_SETUP_LINES)  # an install from before the plug-in
    install.add_user_setup(scripts)
    install.add_user_setup(scripts)
    text = setup.read_text()
    assert text.count("_pfnn_keys.load_plugin()") == 1 and text.count("install_menu()") == 1
    assert text.startswith("print('mine')\n")
