"""The crowd in Maya (issue 18) against the recorder of the Maya API (tests/maya_fake) and a real server:
every selected character root on its own stored curve, one request, keys in one undo chunk, the avoidance
report in the window; a bad row or an impossible arrival on one character keys nothing and names it."""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT / "clients" / "maya", ROOT / "tests" / "maya_fake", ROOT / "tests", ROOT / "service"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from maya import cmds  # noqa: E402  (the recorder)

from maya_fake.scene import SCENE  # noqa: E402
from pfnn_locomotion.client import LocomotionClient  # noqa: E402
from pfnn_maya import crowd, ui, workflow  # noqa: E402
from pfnn_maya.errors import UserError  # noqa: E402
from pfnn_maya.settings import Settings  # noqa: E402
from server_fixtures import running_server  # noqa: E402,F401  (the session's real server)

# three straight paths through the origin (Maya Y-up world, cm), 250 cm from it each, within 40 degrees of the
# skeletons' rest facing (+Z: no turn on the spot): walking at one speed they meet there
S, C = 250.0 * math.sin(math.radians(40.0)), 250.0 * math.cos(math.radians(40.0))
PATHS = {
    "Ann_": [(-S, 0.0, -C), (0.0, 0.0, 0.0), (S, 0.0, C)],
    "Bob_": [(0.0, 0.0, -250.0), (0.0, 0.0, 0.0), (0.0, 0.0, 250.0)],
    "Cid_": [(S, 0.0, -C), (0.0, 0.0, 0.0), (-S, 0.0, C)],
}


@pytest.fixture
def scene():
    SCENE.reset()
    yield SCENE
    SCENE.reset()


def make_crowd(server, prefixes=tuple(PATHS), priorities=None):
    """A skeleton per prefix, each with its curve and rows stored on its root; all roots selected."""
    settings = Settings(server=server.target, start_frame=10)
    roots = []
    for prefix in prefixes:
        root = workflow.create_skeleton(settings, name_prefix=prefix)
        x, z = PATHS[prefix][0][0], PATHS[prefix][0][2]  # the character starts where it stands: at its curve's start
        cmds.setAttr(f"{root}.translate", x, cmds.getAttr(f"{root}.translate")[0][1], z)
        settings.path_curve = SCENE.make_curve(prefix + "path", PATHS[prefix])
        settings.gait_rows = ["walk 0"]
        crowd.store_character(settings, priority=(priorities or {}).get(prefix, 0))
        roots.append(root)
    settings.character_root, settings.path_curve = "", ""  # the window names no character
    cmds.select(*roots)
    return settings, roots


def _state():
    return copy.deepcopy((SCENE.nodes, SCENE.connections))


def test_three_selected_roots_one_request_one_undo_chunk_and_the_report(scene, running_server, monkeypatch):
    settings, roots = make_crowd(running_server, priorities={"Cid_": 5})
    calls = []
    real = LocomotionClient.animate

    def animate(self, request, *args, **kwargs):
        calls.append([c.id for c in request.characters])
        return real(self, request, *args, **kwargs)

    monkeypatch.setattr(LocomotionClient, "animate", animate)
    before = len(scene.calls)
    outcome = crowd.generate_crowd(settings)
    assert calls == [["Ann_Hips", "Bob_Hips", "Cid_Hips"]]  # one request, every character
    new = scene.calls[before:]
    changes = [c for c in new if c.name in ("animLayer", "setKeyframe", "setAttr", "addAttr", "MFnAnimCurve.addKeys")]
    assert len({c.chunk for c in changes}) == 1 and None not in {c.chunk for c in changes}
    assert len([c for c in new if c.name == "undoInfo" and c.kwargs.get("openChunk")]) == 1
    keyed = {plug.split(".")[0].split("_")[0] for plug in scene.anim_curves()}
    assert keyed == {"Ann", "Bob", "Cid"} and len(scene.anim_curves()) == 3 * 96
    assert [c[0] for c in outcome.characters] == roots
    lines = outcome.lines
    assert lines[0].startswith("Good: 3 characters, avoidance on, no collisions"), lines
    assert any("gave way, arrives" in line for line in lines[1:4])
    assert "kept its pace" in next(line for line in lines if line.startswith("Cid_Hips:"))
    assert outcome.report.min_separation_cm >= 60.0 and not outcome.report.collisions
    assert all(q and q[0].startswith(("Good", "Check")) for q in outcome.quality.values())
    cmds.undo()  # one step takes every character's keys back
    assert scene.anim_curves() == {}
    assert all(cmds.getAttr(f"{r}.rotate")[0] == (0.0, 0.0, 0.0) for r in roots)


def test_avoidance_off_reports_the_collision(scene, running_server):
    settings, _ = make_crowd(running_server, ("Ann_", "Cid_"))  # mirror images: they meet at the origin
    outcome = crowd.generate_crowd(settings, options=crowd.CrowdOptions(avoidance=False))
    assert outcome.lines[0].startswith("Check: 2 characters, avoidance off: 1 pair(s) closer than their radii")
    assert outcome.report.collisions and outcome.report.collisions[0][:2] == ("Ann_Hips", "Cid_Hips")


def test_an_impossible_arrival_on_one_character_keys_nothing_and_names_it(scene, running_server):
    settings, roots = make_crowd(running_server)
    cmds.setAttr(f"{roots[1]}.{crowd.ROWS_ATTR}", "walk 0 arrive=14", type="string")
    before = _state()
    with pytest.raises(UserError, match=r"Character 'Bob_Hips': the server rejected gait segment 1: arrival_frame"):
        crowd.generate_crowd(settings)
    assert _state() == before and scene.anim_curves() == {}


def test_a_bad_row_on_one_character_is_named_before_anything_is_sent(scene, running_server, monkeypatch):
    settings, roots = make_crowd(running_server)
    cmds.setAttr(f"{roots[2]}.{crowd.ROWS_ATTR}", "walk 0\nrun 50%", type="string")
    monkeypatch.setattr(LocomotionClient, "animate", lambda *a, **k: pytest.fail("nothing may be sent"))
    before = _state()
    with pytest.raises(UserError, match=r"character 'Cid_Hips': gait row 2 \('run 50%'\): unknown gait 'run'"):
        crowd.generate_crowd(settings)
    assert _state() == before


def test_a_root_without_a_stored_curve_is_named_and_the_windows_root_uses_the_window(scene, running_server):
    settings, roots = make_crowd(running_server, ("Ann_", "Bob_"))
    other = workflow.create_skeleton(settings, name_prefix="Dan_")
    cmds.select(*roots, other)
    settings.character_root = ""
    with pytest.raises(UserError, match="character 'Dan_Hips' has no path: pick its root and its curve"):
        crowd.generate_crowd(settings, roots=[*roots, other])
    settings.character_root, settings.path_curve = other, SCENE.make_curve("Dan path", PATHS["Cid_"])
    assert crowd.crowd_roots(settings) == [*roots, other]
    outcome = crowd.generate_crowd(settings)
    assert len(outcome.characters) == 3 and outcome.lines[0].startswith(("Good", "Check"))


def test_store_needs_a_root_and_a_curve(scene, running_server):
    with pytest.raises(UserError, match="Character root is empty or gone"):
        crowd.store_character(Settings(server=running_server.target))
    root = workflow.create_skeleton(Settings(server=running_server.target))
    with pytest.raises(UserError, match="Path curve is empty"):
        crowd.store_character(Settings(server=running_server.target, character_root=root))
    with pytest.raises(UserError, match="no selected PFNN|select the PFNN character roots"):
        cmds.select(clear=True)
        crowd.generate_crowd(Settings(server=running_server.target))


def test_the_window_animates_the_selected_roots_and_lists_the_report(scene, running_server):
    settings, _ = make_crowd(running_server, ("Ann_", "Bob_"))
    ui.show(settings)
    press = next(v["command"] for v in scene.ui.values() if v.get("label") == "Animate selected characters")
    press()
    lines = cmds.textScrollList("pfnnCrowdReport", query=True, allItems=True)
    assert lines and lines[0].startswith("Good: 2 characters, avoidance on")
    assert cmds.text(ui.C["status"], query=True, label=True).startswith(lines[0])
    assert len(scene.anim_curves()) == 2 * 96
