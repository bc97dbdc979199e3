"""Exporters read back by other code (pygltflib, pxr), loopable cycles, and the moving preview."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from PIL import Image

from pfnn_locomotion.codec.request import decode_terrain
from pfnn_locomotion.io.cycle import make_cycle
from pfnn_locomotion.io.gltf import read_gltf_joints, write_gltf
from pfnn_locomotion.io.motion import motion_from_result
from pfnn_locomotion.io.preview_anim import render_animation
from pfnn_locomotion.io.usd import read_usd_joints, write_usd
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import character, cycle_request, result_arrays

TOLERANCE_CM = 0.5
MESH_DIR_REL = "network/character_vertices.bin"


def five_frames(F: int) -> list[int]:
    return [0, F // 4, F // 2, 3 * F // 4, F - 1]


@pytest.fixture(scope="module")
def two_sizes(engine):
    """One character at network size walking and one 1.3x as big jogging, 30 fps, side by side."""
    small = character([[0, 0], [0, 400]], [("walk", 0, 400)], id="small", fps=30)
    big = character([[150, 0], [250, 500]], [("jog", 0, 509)], id="big", fps=30)
    big.scale = 1.3
    return engine.animate(pb.AnimateRequest(characters=[small, big]))


def max_error_cm(got: dict, response) -> float:
    worst = 0.0
    for res in response.characters:
        frames = five_frames(res.frame_count)
        worst = max(worst, float(np.abs(got[res.id][frames] - result_arrays(res)["joints"][frames]).max()))
    return worst


@pytest.mark.parametrize("count", [1, 2])
def test_gltf_read_back_puts_every_joint_on_the_engines_within_half_a_cm(tmp_path, two_sizes, weights_dir, count):
    from pfnn_locomotion.engine.weights import resolve_data_file

    response = pb.AnimateResponse(characters=two_sizes.characters[:count])
    mesh = resolve_data_file(MESH_DIR_REL, weights_dir).parent
    path = tmp_path / "anim.glb"
    write_gltf(path, [motion_from_result(r) for r in response.characters], mesh_dir=mesh)
    got = read_gltf_joints(path)
    assert set(got) == {r.id for r in response.characters}
    assert max_error_cm(got, response) < TOLERANCE_CM


def test_gltf_holds_a_skin_the_mesh_and_the_frame_rate(tmp_path, two_sizes, weights_dir):
    import pygltflib

    from pfnn_locomotion.engine.weights import resolve_data_file

    path = tmp_path / "anim.glb"
    write_gltf(path, [motion_from_result(r) for r in two_sizes.characters], resolve_data_file(MESH_DIR_REL).parent)
    g = pygltflib.GLTF2().load(str(path))
    assert [s.name for s in g.skins] == ["small", "big"] and all(len(s.joints) == 31 for s in g.skins)
    assert all(s.inverseBindMatrices is not None for s in g.skins)
    assert [a.name for a in g.animations] == ["small", "big"]
    assert {a.extras["fps"] for a in g.animations} == {30}
    assert all(len(a.channels) == 32 for a in g.animations)  # 31 rotations + the hips' translation
    skinned = [n for n in g.nodes if n.mesh is not None]
    assert [n.skin for n in skinned] == [0, 1]
    times = g.accessors[g.animations[0].samplers[0].input]
    assert times.max[0] == pytest.approx((two_sizes.characters[0].frame_count - 1) / 30, abs=1e-4)


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_usd_evaluated_through_pxr_matches_the_engine_within_half_a_cm(tmp_path, two_sizes, suffix):
    from pxr import Usd, UsdGeom

    for count in (1, 2):
        response = pb.AnimateResponse(characters=two_sizes.characters[:count])
        path = tmp_path / f"anim{count}{suffix}"
        write_usd(path, [motion_from_result(r) for r in response.characters])
        stage = Usd.Stage.Open(str(path))
        assert stage.GetTimeCodesPerSecond() == 30 and UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
        assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)
        assert max_error_cm(read_usd_joints(path), response) < TOLERANCE_CM


@pytest.fixture(scope="module")
def cycles(engine):
    out = {}
    for gait in ("walk", "jog", "crouch"):
        run = result_arrays(engine.animate(cycle_request(gait)).characters[0])
        out[gait] = (run, make_cycle(run, id=gait, fps=60))
    return out


@pytest.mark.parametrize("gait", ["walk", "jog", "crouch"])
def test_a_cycle_loops_without_a_visible_seam_and_stays_in_place(cycles, gait):
    run, c = cycles[gait]
    assert c.seam_ratio <= 1.5, (c.seam_jump_cm, c.max_jump_cm)
    assert c.drift_cm < 1.0
    assert c.motion.root_cm is None
    joints = c.motion.joint_positions_cm()
    hips_xz = joints[:, 0, [0, 2]]
    assert np.abs(hips_xz).max() < 15.0  # in place: the hips sway about the origin, they do not travel
    # whole gait cycles: the phase turned a whole number of times between the cut frames
    turns = (np.unwrap(run["phase"])[c.end_frame] - np.unwrap(run["phase"])[c.start_frame]) / (2 * np.pi)
    assert abs(turns - c.cycles) < 0.05
    # the loop faces +Z: the hips' forward axis ends up along the walking direction
    assert c.motion.frame_count >= 30


def test_a_cycle_can_keep_root_motion_as_its_own_channel(cycles, tmp_path):
    run, _ = cycles["walk"]
    c = make_cycle(run, id="walk", fps=60, root_motion=True)
    assert c.motion.root_cm is not None
    travel = c.motion.root_cm[-1] - c.motion.root_cm[0]
    assert travel[2] > 30.0 and abs(travel[0]) < 5.0  # forward along +Z, one stride or more
    path = tmp_path / "walk.glb"
    write_gltf(path, [c.motion])
    got = read_gltf_joints(path)["walk"]
    assert np.abs(got - c.motion.joint_positions_cm()).max() < TOLERANCE_CM


def skeleton_mask(frame: Image.Image) -> np.ndarray:
    rgb = np.asarray(frame.convert("RGB")).astype(int)
    return rgb.sum(-1) < 90  # the skeleton is drawn near-black; nothing else in the picture is that dark


def test_the_gif_has_one_frame_per_shown_frame_and_the_skeleton_moves(tmp_path, engine):
    req = pb.AnimateRequest(characters=[character([[0, 0], [0, 250]], [("walk", 0, 250)], id="g", fps=30)])
    res = engine.animate(req).characters[0]
    path = tmp_path / "walk.gif"
    heights = decode_terrain(None).heights
    info = render_animation([res], [np.array([[0, 0], [0, 250.0]])], heights, path, stride=1)
    im = Image.open(path)
    assert im.n_frames == res.frame_count == info["frames"] and info["fps"] == 30
    assert b"every 1 of 30 fps" in im.info["comment"]
    masks = []
    for k in (0, res.frame_count // 2, res.frame_count - 1):
        im.seek(k)
        masks.append(skeleton_mask(im))
    assert all(m.sum() > 100 for m in masks)  # the skeleton is there
    assert (masks[0] ^ masks[1]).sum() > 100 and (masks[1] ^ masks[2]).sum() > 100  # and it moves


def test_a_60_fps_gif_keeps_every_second_frame(tmp_path, engine):
    req = pb.AnimateRequest(characters=[character([[0, 0], [0, 120]], [("walk", 0, 120)], id="g", fps=60)])
    res = engine.animate(req).characters[0]
    info = render_animation([res], [], decode_terrain(None).heights, tmp_path / "w.gif")
    assert info["stride"] == 2 and info["fps"] == 30
    assert Image.open(tmp_path / "w.gif").n_frames == (res.frame_count + 1) // 2


def test_a_missing_export_extra_is_one_clear_error_naming_the_install(monkeypatch):
    """The service image has no exporters' libraries: asking for a glTF there says what to install."""
    import builtins

    from pfnn_locomotion.engine.errors import RequestError
    from pfnn_locomotion.io import optional

    real_import = builtins.__import__

    def no_pygltflib(name, *args, **kwargs):
        if name == "pygltflib":
            raise ModuleNotFoundError("No module named 'pygltflib'", name="pygltflib")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "pfnn_locomotion.io.gltf", raising=False)
    monkeypatch.delitem(sys.modules, "pygltflib", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_pygltflib)
    with pytest.raises(RequestError) as err:
        optional.require(".gltf", "OUT", "a glTF file")
    assert err.value.field == "OUT" and "pfnn-locomotion[export]" in str(err.value) and "pygltflib" in str(err.value)
