"""The motion-quality targets of docs/quality.md (shared/docs) on small scenes, IK on, measured by the same
code as the quality table (`benchmarks/quality.py`): no penetration on a slope and over a bump, planted feet
on rough ground neither floating nor going through, a smooth
90-degree corner, no teleport from a pose away from the path, bone lengths kept, a smooth stand-walk-stand,
an arrival frame met."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

import quality
from pfnn_locomotion.engine.geometry.terrain import HeightfieldTerrain
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import character, heightfield_proto


def measure(engine, *chars, terrain=None) -> dict:
    """The quality-table row of one request (IK as each character asks; on by default)."""
    req = pb.AnimateRequest(characters=list(chars))
    if terrain is not None:
        req.terrain.CopyFrom(heightfield_proto(terrain))
    return quality.evaluate("test", req, engine.animate(req), ik=True)


def slope(degrees: float) -> HeightfieldTerrain:
    z = np.arange(-100.0, 801.0, 10.0)
    h = np.tan(np.radians(degrees)) * np.clip(z - 150.0, 0.0, 300.0)
    return HeightfieldTerrain(-150.0, -100.0, 10.0, np.tile(h[:, None], (1, 31)))


def bump(height_cm: float = 15.0, radius_cm: float = 50.0) -> HeightfieldTerrain:
    x, z = np.meshgrid(np.arange(-150.0, 151.0, 5.0), np.arange(-100.0, 601.0, 5.0))
    return HeightfieldTerrain(-150.0, -100.0, 5.0, height_cm * np.exp(-(x**2 + (z - 250.0) ** 2) / radius_cm**2))


def rough(amplitude_cm: float = 24.0) -> HeightfieldTerrain:
    """Uneven ground like the release's rough heightmap: hills about 2.5 m across, +-`amplitude_cm` with
    ripples on them, slopes up to about 45 degrees: the ground under a foot is far from the root height."""
    x, z = np.meshgrid(np.arange(-150.0, 151.0, 5.0), np.arange(-100.0, 601.0, 5.0))
    h = amplitude_cm * (0.6 * np.sin(z / 40.0) * np.cos(x / 45.0) + 0.4 * np.sin((x + z) / 19.0 + 1.0))
    return HeightfieldTerrain(-150.0, -100.0, 5.0, h)


@pytest.fixture(scope="module")
def on_slope(engine):
    return measure(engine, character([[0, 0], [0, 600]], [("walk", 0, 600)]), terrain=slope(15.0))


def test_no_penetration_on_a_slope_with_ik(on_slope):
    assert on_slope["penetration_cm"] <= 0.05, on_slope["penetration_share"]


def test_no_penetration_over_a_bump_with_ik(engine):
    row = measure(engine, character([[0, 0], [0, 500]], [("walk", 0, 500)]), terrain=bump())
    assert row["penetration_cm"] <= 0.05, row["penetration_share"]


def test_planted_feet_stand_on_rough_ground_without_floating(engine):
    # Heel and toe each stand on their own ground: floats within 1 cm of the mocap's, nothing through the
    # ground, toe holds kept (moving the whole foot by one ground delta floated the toe 5.8 cm here).
    row = measure(engine, character([[0, 0], [0, 500]], [("walk", 0, 500)]), terrain=rough())
    assert row["penetration_cm"] <= 0.05, row["penetration_share"]
    assert quality.MOCAP_FLOAT["toe"][0] - 1 <= row["float_toe_cm"] <= quality.MOCAP_FLOAT["toe"][1] + 1
    assert quality.MOCAP_FLOAT["heel"][0] - 1 <= row["float_cm"] <= quality.MOCAP_FLOAT["heel"][1] + 1
    assert row["foot_skate_toe_cm"] <= 0.15


def test_bone_lengths_kept_and_rotations_give_the_positions(on_slope):
    assert on_slope["bone_length_change"] < 1e-3
    assert on_slope["fk_mismatch_cm"] < 0.5


@pytest.mark.parametrize("gait", ["walk", "jog"])
def test_ninety_degree_corner_turns_over_several_frames(engine, gait):
    row = measure(engine, character([[0, 0], [0, 300], [300, 300]], [(gait, 0, 600)]))
    assert row["max_yaw_step_deg"] <= 6.0
    assert row["path_dev_max_cm"] < row["path_dev_max_target_cm"]  # within the corner easing radius


def test_starts_from_a_pose_away_from_the_path_without_teleport(engine):
    ch = character([[0, 0], [0, 400]], [("walk", 0, 400)])
    pose = quality.place_pose(engine.engine.neutral_pos, 60.0, -80.0, np.radians(60))
    ch.joint_positions_cm.extend(pose.reshape(-1).tolist())
    row = measure(engine, ch)
    assert row["start_offset_cm"] < 5.0


def test_stand_walk_stand_is_smooth(engine):
    segs = [
        dict(gait="stand", start_cm=0, end_cm=0, stand_seconds=1.0),
        ("walk", 0, 400),
        dict(gait="stand", start_cm=400, end_cm=400, stand_seconds=1.0),
    ]
    row = measure(engine, character([[0, 0], [0, 400]], segs))
    assert len(row["gait_change_frames"]) == 2  # leaving the first pause, reaching the second
    assert row["transition_ratio"] < 1.5


def _crossing_frame(root_xz: np.ndarray, path_xz: np.ndarray, distance_cm: float) -> float:
    """When the root first reaches `distance_cm` along the drawn polyline, computed here (not with the
    engine's `metrics`, which it uses to correct its own arrivals): each frame's nearest point on every
    segment of the drawn path by brute force, its arc length, then linear interpolation between frames."""
    a, b = path_xz[:-1], path_xz[1:]
    seg = b - a
    seg_len = np.linalg.norm(seg, axis=1)
    start = np.r_[0.0, np.cumsum(seg_len)[:-1]]
    t = np.clip(np.einsum("fsk,sk->fs", root_xz[:, None] - a[None], seg) / seg_len**2, 0.0, 1.0)
    nearest = a[None] + t[..., None] * seg[None]
    k = np.argmin(np.linalg.norm(root_xz[:, None] - nearest, axis=-1), axis=1)
    along = start[k] + t[np.arange(len(k)), k] * seg_len[k]
    i = int(np.flatnonzero(along >= distance_cm)[0])
    return i - 1 + (distance_cm - along[i - 1]) / (along[i] - along[i - 1])


@pytest.mark.parametrize("path", [[[0, 0], [0, 600]], [[0, 0], [0, 300], [300, 600]]])
def test_arrival_frame_met_within_one_frame(engine, path):
    segs = [dict(gait="walk", start_cm=0, end_cm=400, arrival_frame=270), ("walk", 400, 600)]
    req = pb.AnimateRequest(characters=[character(path, segs)])
    res = engine.animate(req).characters[0]
    root = np.asarray(res.root_position_cm).reshape(-1, 3)[:, [0, 2]]
    crossed = _crossing_frame(root, np.asarray(path, np.float64), 400.0)
    assert abs(crossed - 270) <= 1.0, crossed
