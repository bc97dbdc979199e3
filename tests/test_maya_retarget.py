"""An artist's own skeleton in Maya (through the recorder) against a real server: a Mixamo-named T-pose
skeleton at 0.9x the network's size whose bind pose sits in `rotate` (as Mixamo's FBX joints do), and a
HumanIK-named A-pose skeleton with a `Character1_` prefix under a moved group in a Z-up metre scene, both
with random joint orients and rotate orders. The recorder's own FK of the keys must put their ankles on the
network's ankles (the service's result at the leg-length scale the client sends) within 2 cm."""

from __future__ import annotations

import copy
import json
import random
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
for p in (ROOT / "clients" / "maya", ROOT / "tests" / "maya_fake", ROOT / "tests", ROOT / "service", ROOT):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from maya import cmds  # noqa: E402  (the recorder)

from maya_fake.scene import SCENE, euler_matrix  # noqa: E402
from pfnn_locomotion.client import axes, retarget  # noqa: E402
from pfnn_locomotion.client.skeleton import SkeletonDef  # noqa: E402
from pfnn_maya import ui, workflow  # noqa: E402
from pfnn_maya.errors import UserError  # noqa: E402
from pfnn_maya.rig_math import ROTATE_ORDERS  # noqa: E402
from pfnn_maya.settings import Settings  # noqa: E402
from rig_layouts import HUMANIK, MIXAMO, humanoid  # noqa: E402
from server_fixtures import running_server  # noqa: E402,F401
from test_maya_client import _maya_axes as _to_scene  # noqa: E402
from test_maya_client import scene  # noqa: E402, F401  (a fixture: the recorder, reset per test)

FOOT_TOLERANCE_CM = 2.0
PATH_CM = [(0.0, 0.0, 0.0), (0.0, 0.0, 120.0), (100.0, 0.0, 220.0)]  # service axes (Y up), cm


def build_skeleton(bones, prefix="", up="y", group=None, group_at=(0.0, 0.0, 0.0), seed=1):
    """Joints for `bones` (rig_layouts: Z-up metre heads) with random jointOrient, rotate and rotate order,
    translated so that their world heads land on the layout. Returns the root (the group or the hips)."""
    rng = random.Random(seed)
    parent_world = {}
    if group:
        g = SCENE.add("transform", group)
        g.attrs["translate"] = list(_to_scene(group_at, up))
    for name, parent, head, _ in bones:
        node = SCENE.add("joint", prefix + name, prefix + parent if parent else group)
        world = np.array(_to_scene(axes.service_from_z_up(head, axes.CM_PER_M), up))
        if parent:
            p_rot, p_pos = parent_world[parent]
        else:
            p_rot, p_pos = np.eye(3), np.array(_to_scene(group_at, up)) if group else np.zeros(3)
        jo = [rng.uniform(-1.0, 1.0) for _ in range(3)]
        r = [rng.uniform(-0.6, 0.6) for _ in range(3)]
        order = rng.randrange(6)
        node.attrs.update(jointOrient=jo, rotate=r, rotateOrder=order, translate=list(p_rot.T @ (world - p_pos)))
        parent_world[name] = (p_rot @ euler_matrix(jo) @ euler_matrix(r, ROTATE_ORDERS[order]), world)
    return group or prefix + bones[0][0]


def world_cm(node):
    return SCENE.world_matrix(node)[:3, 3]


def mixamo(scene):
    bones = humanoid(MIXAMO, 0.9, 0.0, thigh=0.36, shin=0.40)
    return build_skeleton(bones), ("mixamorig:LeftFoot", "mixamorig:RightFoot"), bones


def humanik_z_up(scene):
    scene.units["linear"], scene.up_axis = "m", "z"
    bones = humanoid(HUMANIK, 1.05, 40.0, thigh=0.45, shin=0.41, elbow_deg=10.0)
    root = build_skeleton(bones, "Character1_", "z", "Character1_Reference", (50.0, -30.0, 0.0), seed=2)
    return root, ("Character1_LeftFoot", "Character1_RightFoot"), bones


def _setup(server, root):
    settings = Settings(server=server.target, gait_rows=["walk 0"], start_frame=10, character_root=root)
    settings.path_curve = SCENE.make_curve("path", [_to_scene(p, SCENE.up_axis) for p in PATH_CM])
    return settings


def ankle_error_cm(outcome, ankles, up):
    """Worst distance of the keyed ankles (the recorder's FK at each key time) to the network's ankles."""
    sk = SkeletonDef.bundled()
    pos = np.array(outcome.result.joint_positions_cm, float).reshape(-1, 31, 3)
    frames = outcome.frames
    worst = 0.0
    for f in range(0, frames, 2):
        SCENE.current_time = outcome.first_frame + f * (outcome.last_frame - outcome.first_frame) / (frames - 1)
        for node, joint in zip(ankles, ("LeftFoot", "RightFoot")):
            want = np.array(_to_scene(pos[f, sk.names.index(joint)], up))
            worst = max(worst, float(np.linalg.norm(world_cm(node) - want)))
    return worst


def euler_jumps(scene):
    worst = 0.0
    for plug, curve in scene.anim_curves().items():
        if ".rotate" in plug:
            values = [v for _, v in sorted(curve.keys)]
            worst = max([worst] + [abs(b - a) for a, b in zip(values, values[1:])])
    return worst


@pytest.mark.parametrize("make,preset", [(mixamo, "mixamo"), (humanik_z_up, "humanik")])
def test_an_artists_skeleton_walks_with_its_ankles_on_the_networks(scene, running_server, make, preset):
    root, ankles, bones = make(scene)
    rest_lengths = {
        n: np.linalg.norm(world_cm(scene.resolve(n).name) - world_cm(scene.resolve(n).parent))
        for n in [c.name for c in scene.nodes.values() if c.type == "joint"]
        if scene.resolve(n).parent and scene.resolve(scene.resolve(n).parent).type == "joint"
    }
    settings = _setup(running_server, root)
    outcome = workflow.generate(settings)
    assert outcome.preset == preset
    worst = ankle_error_cm(outcome, ankles, scene.up_axis)
    print(f"maya {preset}: {outcome.frames} frames, worst ankle error {worst:.3f} cm")
    assert worst < FOOT_TOLERANCE_CM
    for t in (outcome.first_frame, outcome.last_frame):
        scene.current_time = t
        for n, length in rest_lengths.items():
            assert np.linalg.norm(world_cm(n) - world_cm(scene.resolve(n).parent)) == pytest.approx(length, abs=1e-6)
    assert euler_jumps(scene) < 2.0  # no 180/360-degree flips between keys
    stored = json.loads(cmds.getAttr(f"{root}.{retarget.MAYA_MAP_ATTRIBUTE}"))
    assert stored["preset"] == preset and stored["joints"]["LeftFoot"] == ankles[0]
    assert ankles[0] in stored["rest"]
    # a second run starts from the stored rest pose, not from the keyed one, and lands the same way
    again = workflow.generate(settings)
    assert ankle_error_cm(again, ankles, scene.up_axis) < FOOT_TOLERANCE_CM


def test_a_skeleton_missing_a_leg_joint_is_refused_by_name_and_nothing_changes(scene, running_server):
    root, _, _ = mixamo(scene)
    cmds.delete("mixamorig:LeftLeg")
    settings = _setup(running_server, root)
    before = copy.deepcopy((scene.nodes, scene.connections))
    with pytest.raises(
        UserError,
        match=r"no bone 'mixamorig:LeftLeg' \(LeftLeg\), 'mixamorig:LeftFoot' "
        r"\(LeftFoot\) for the 'mixamo' preset",
    ):
        workflow.generate(settings)
    assert (scene.nodes, scene.connections) == before and scene.anim_curves() == {}


def test_the_window_shows_detects_and_edits_the_joint_map(scene, running_server):
    root, _, _ = mixamo(scene)
    ui.show(_setup(running_server, root))
    cmds.textFieldButtonGrp(ui.C["root"], edit=True, text=root)
    detect = next(v["command"] for v in scene.ui.values() if v.get("label") == "Detect joint map")
    detect()
    rows = cmds.textScrollList(ui.C["map"], query=True, allItems=True)
    assert "LeftLeg * -> mixamorig:LeftLeg" in rows and "LHipJoint -> (unmapped)" in rows
    assert "22 of 31 joints mapped" in cmds.text(ui.C["status"], query=True, label=True)
    cmds.textFieldButtonGrp(ui.C["map_row"], edit=True, text="LeftToeBase=")
    scene.ui["pfnnMapRow"]["buttonCommand"]()
    stored = json.loads(cmds.getAttr(f"{root}.{retarget.MAYA_MAP_ATTRIBUTE}"))
    assert stored["preset"] == "custom" and "LeftToeBase" not in stored["joints"]
    cmds.textFieldButtonGrp(ui.C["map_row"], edit=True, text="LeftLeg=")
    scene.ui["pfnnMapRow"]["buttonCommand"]()
    assert "required joint(s) LeftLeg" in scene.dialogs[-1]["message"]
