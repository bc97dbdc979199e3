"""The glTF export imported by Blender's own importer (`bpy.ops.import_scene.gltf`): its armatures' joints sit
on the engine's joint positions. The file and the expected joints come from `pfnn-locomotion animate` run
with the main environment's Python (PFNN_SERVER_PYTHON: this one has no onnxruntime)."""

from __future__ import annotations

import json
import os
import subprocess

import bpy
import pytest

from pfnn_locomotion.client.skeleton import SkeletonDef

from .conftest import server_fixtures

TOLERANCE_CM = 0.5
FPS = 30


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Two characters (network size walking, 1.3x jogging) written as `anim.glb` with the demo mesh,
    and the response (`anim.json`) it came from."""
    python = os.environ.get("PFNN_SERVER_PYTHON")
    if not python:
        pytest.skip("PFNN_SERVER_PYTHON (the main environment's python) is needed to run the engine")
    d = tmp_path_factory.mktemp("gltf")

    def char(id, path, gait, length, scale):
        return {
            "id": id,
            "path_xz_cm": path,
            "scale": scale,
            "segments": [{"gait": gait, "start_cm": 0, "end_cm": length}],
            "options": {"output_fps": FPS},
        }

    request = {
        "characters": [
            char("small", [0, 0, 0, 400], "GAIT_WALK", 400, 1.0),
            char("big", [150, 0, 250, 500], "GAIT_JOG", 509, 1.3),
        ]
    }
    (d / "req.json").write_text(json.dumps(request))
    argv = [python, "-m", "pfnn_locomotion", "animate", str(d / "req.json"), "--out", str(d / "anim.glb")]
    argv += ["--json", str(d / "anim.json"), "--with-mesh"]
    run = subprocess.run(argv, env=server_fixtures.server_env(), capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    return d / "anim.glb", json.loads((d / "anim.json").read_text())["characters"]


def head_cm(arm, bone: str) -> tuple:
    """A pose bone's head in world space, as a service point (cm, Y up): Blender's (x, y, z) m is (x, z, -y)."""
    x, y, z = arm.matrix_world @ arm.pose.bones[bone].head
    return (100 * x, 100 * z, -100 * y)


def test_imported_armatures_sit_on_the_engines_joints_at_five_frames(exported, scene):
    path, characters = exported
    scene.render.fps, scene.render.fps_base = FPS, 1.0
    assert bpy.ops.import_scene.gltf(filepath=str(path)) == {"FINISHED"}
    joints = SkeletonDef.bundled().names
    meshes = [o for o in bpy.data.objects if o.type == "MESH" and o.find_armature() is not None]
    assert sorted(m.find_armature().name for m in meshes) == ["big", "small"]  # the skinned demo mesh, each
    worst, checked = 0.0, 0
    for ch in characters:
        arm = bpy.data.objects[ch["id"]]
        ad = arm.animation_data
        if ad.action is None:  # the importer makes the first animation active; the others wait in the NLA
            strip = ad.nla_tracks[0].strips[0]
            ad.action, ad.action_slot = strip.action, strip.action_slot
        assert ad.action.name == ch["id"]
        F = ch["frame_count"]
        expected = ch["joint_positions_cm"]
        for f in (0, F // 4, F // 2, 3 * F // 4, F - 1):
            scene.frame_set(f)  # the importer keys time t at frame t * fps
            for j, name in enumerate(joints):
                got = head_cm(arm, name)
                want = expected[3 * (31 * f + j) : 3 * (31 * f + j) + 3]
                worst = max(worst, max(abs(a - b) for a, b in zip(got, want)))
                checked += 1
    assert checked == 2 * 5 * 31
    assert worst < TOLERANCE_CM, worst
    print(f"worst joint error after Blender's import: {worst:.4f} cm")
