"""Directing the character (issue 15), in-process on the real weights: each facing mode, turning on the spot
at the start and after arriving. Facings are computed here from the returned roots and the drawn path, not
with the engine's own functions."""

from __future__ import annotations

import numpy as np
import pytest

from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import character, result_arrays


def _animate(engine, ch) -> dict:
    res = engine.animate(pb.AnimateRequest(characters=[ch])).characters[0]
    out = result_arrays(res)
    out["warnings"] = list(res.warnings)
    return out


def _deg(a: np.ndarray) -> np.ndarray:
    """Absolute angles (rad, any winding) as degrees in [0, 180]."""
    return np.degrees(np.abs(np.angle(np.exp(1j * np.asarray(a)))))


def _pose(engine, yaw: float) -> list[float]:
    """The neutral pose at the origin facing `yaw`."""
    p = engine.engine.neutral_pos
    c, s = np.cos(yaw), np.sin(yaw)
    world = np.stack([p[:, 0] * c + p[:, 2] * s, p[:, 1], -p[:, 0] * s + p[:, 2] * c], -1)
    return world.reshape(-1).tolist()


def test_strafe_keeps_a_fixed_world_yaw(engine):
    seg = {"gait": "walk", "start_cm": 0, "end_cm": 600, "facing": pb.FACING_FIXED, "facing_yaw_rad": np.pi / 2}
    r = _animate(engine, character([[0, 0], [0, 600]], [seg]))
    err = _deg(r["yaw"] - np.pi / 2)
    assert err.mean() < 5.0 and err.max() < 15.0, (err.mean(), err.max())
    assert abs(r["root"][-1, 2] - 600) < 5 and np.abs(r["root"][:, 0]).max() < 10  # still on the path


def test_backward_faces_against_the_path(engine):
    seg = {"gait": "walk", "start_cm": 0, "end_cm": 400, "facing": pb.FACING_BACKWARD}
    r = _animate(engine, character([[0, 0], [0, 400]], [seg]))
    err = _deg(r["yaw"] - np.pi)
    assert err.mean() < 5.0 and err.max() < 15.0, (err.mean(), err.max())
    assert abs(r["root"][-1, 2] - 400) < 10  # walking backwards it stalls about 8 cm short (docs/engine.md)


def test_facing_a_target_while_circling_it(engine):
    th = np.linspace(0, 2 * np.pi, 73)
    circle = np.stack([300 * np.cos(th), 300 * np.sin(th)], -1)
    seg = {
        "gait": "walk",
        "start_cm": 0,
        "end_cm": 2 * np.pi * 300 - 2,
        "facing": pb.FACING_TARGET,
        "facing_target": pb.GroundPoint(x_cm=0, z_cm=0),
    }
    r = _animate(engine, character(circle, [seg]))
    toward = -r["root"][:, [0, 2]]
    err = _deg(r["yaw"] - np.arctan2(toward[:, 0], toward[:, 1]))
    assert err.mean() < 5.0 and err.max() < 15.0, (err.mean(), err.max())


def test_facing_a_target_while_walking_past_it_then_turning(engine):
    """The facing turns fast as it passes a target 3 m to the side (about 180 deg over 4 m), then it turns on
    the spot: the facing is judged while it walks, and the quality report leaves the turn out."""
    seg = {"gait": "walk", "start_cm": 0, "end_cm": 800, "facing": pb.FACING_TARGET}
    ch = character([[0, 0], [0, 800]], [{**seg, "facing_target": pb.GroundPoint(x_cm=300, z_cm=400)}])
    ch.end_facing.yaw_rad = np.pi
    res = engine.animate(pb.AnimateRequest(characters=[ch])).characters[0]
    r = result_arrays(res)
    toward = np.array([300.0, 400.0]) - r["root"][:, [0, 2]]
    err = _deg(r["yaw"] - np.arctan2(toward[:, 0], toward[:, 1]))
    walking = err[20 : int(np.argmax(r["progress"] >= 797.0)) - 20]
    assert walking.mean() < 5.0 and walking.max() < 15.0, (walking.mean(), walking.max())
    assert _deg(r["yaw"][-1] - np.pi) < 10.0
    q = res.quality
    assert q.facing_error_mean_deg < 5.0 and q.facing_error_max_deg < 15.0, (
        q.facing_error_mean_deg,
        q.facing_error_max_deg,
    )


def test_facing_changes_blend_between_segments(engine):
    segs = [
        {"gait": "walk", "start_cm": 0, "end_cm": 300},
        {"gait": "walk", "start_cm": 300, "end_cm": 700, "facing": pb.FACING_FIXED, "facing_yaw_rad": -np.pi / 2},
    ]
    r = _animate(engine, character([[0, 0], [0, 700]], segs))
    steps = _deg(np.diff(np.unwrap(r["yaw"])))
    assert steps.max() < 6.0  # no snap: the turn is spread over frames
    late = r["progress"] > 450
    assert _deg(r["yaw"][late] + np.pi / 2).max() < 15.0


@pytest.mark.parametrize("yaw0", [np.pi, -2.3])
def test_turns_in_place_before_setting_off(engine, yaw0):
    ch = character([[0, 0], [0, 400]], [("walk", 0, 400)])
    ch.joint_positions_cm.extend(_pose(engine, yaw0))
    r = _animate(engine, ch)
    setoff = int(np.argmax(r["progress"] > 5.0))
    assert setoff > 60  # it turned first
    assert np.linalg.norm(r["root"][:setoff, [0, 2]], axis=1).max() < 20.0  # on the spot
    assert _deg(r["yaw"][setoff]) < 10.0  # facing the path when it sets off
    assert _deg(r["yaw"][setoff:]).max() < 15.0  # and no arc after


def test_end_facing_turns_in_place_after_arriving(engine):
    ch = character([[0, 0], [0, 400]], [("walk", 0, 400)])
    ch.end_facing.yaw_rad = np.pi
    r = _animate(engine, ch)
    assert not r["warnings"]
    arrived = int(np.argmax(r["progress"] >= 399.0))
    assert np.linalg.norm(r["root"][arrived:, [0, 2]] - [0, 400], axis=1).max() < 20.0
    assert _deg(r["yaw"][-1] - np.pi) < 10.0


def test_end_facing_toward_a_target(engine):
    ch = character([[0, 0], [0, 400]], [("walk", 0, 400)])
    ch.end_facing.target.x_cm, ch.end_facing.target.z_cm = -300.0, 400.0  # to the character's right
    r = _animate(engine, ch)
    assert _deg(r["yaw"][-1] + np.pi / 2) < 10.0


def test_a_stand_is_still_and_progress_never_decreases(engine):
    segs = [("walk", 0, 300), {"gait": "stand", "start_cm": 300, "end_cm": 300, "stand_seconds": 3}, ("walk", 300, 600)]
    r = _animate(engine, character([[0, 0], [0, 600]], segs))
    assert np.diff(r["progress"]).min() >= 0.0
    start = int(np.argmax(r["progress"] >= 299.0)) + 20
    window = slice(start, start + 140)
    root = r["root"][window][:, [0, 2]]
    assert np.linalg.norm(root - root[0], axis=1).max() <= 1.0


@pytest.mark.parametrize("gait,scale", [("walk", 1.0), ("jog", 1.0), ("crouch", 1.0), ("jog", 2.0)])
def test_no_overshoot_at_the_path_end(engine, gait, scale):
    length = 500.0 * scale
    ch = character([[0, 0], [0, length]], [(gait, 0, length)])
    ch.scale = scale
    r = _animate(engine, ch)
    assert r["root"][:, 2].max() - length <= 3.0 * scale
    assert abs(r["root"][-1, 2] - length) <= 3.0 * scale


def test_frame_0_is_the_given_pose(engine):
    """A pose with the skeleton's bone lengths (a frame the service returned), turned 90 degrees."""
    base = _animate(engine, character([[0, 0], [0, 300]], [("walk", 0, 300)]))
    pose = base["joints"][100].astype(np.float64) - [base["joints"][100, 0, 0], 0, base["joints"][100, 0, 2]]
    pose = np.stack([pose[:, 2], pose[:, 1], -pose[:, 0]], -1)  # turned 90 degrees about +Y
    ch = character([[0, 0], [0, 400]], [("walk", 0, 400)])
    ch.joint_positions_cm.extend(pose.reshape(-1).tolist())
    r = _animate(engine, ch)
    assert np.linalg.norm(r["joints"][0] - pose, axis=-1).max() <= 1.0
    assert np.linalg.norm(np.diff(r["joints"][:30], axis=0), axis=-1).max() < 4.0  # no pop
