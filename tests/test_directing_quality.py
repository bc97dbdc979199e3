"""Issue 15's measured targets on the real weights: still stands, shins that never pass through each other, a
jump that jumps on flat ground, and metrics that scale with the character. The quantities are computed here
from the returned joints where that is short (hips rise, airborne frames, the shins by dense sampling), and
the metric helpers are checked against hand-made cases."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

import quality
from pfnn_locomotion.engine import metrics
from pfnn_locomotion.engine import metrics_directing as md
from pfnn_locomotion.engine.geometry.terrain import FlatTerrain
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import character, result_arrays

HEEL, TOE = (4, 9), (5, 10)


def _run(engine, ch) -> tuple[pb.AnimateRequest, dict]:
    req = pb.AnimateRequest(characters=[ch])
    return req, result_arrays(engine.animate(req).characters[0])


def _dense_shin_gap(j: np.ndarray) -> np.ndarray:
    """Closest distance per frame between the knee-to-heel segments, by sampling each at 41 points."""
    u = np.linspace(0.0, 1.0, 41)[None, :, None]
    left = j[:, None, 3] + u * (j[:, None, 4] - j[:, None, 3])
    right = j[:, None, 8] + u * (j[:, None, 9] - j[:, None, 8])
    return np.linalg.norm(left[:, :, None] - right[:, None, :], axis=-1).min((1, 2))


def test_segment_distance_matches_dense_sampling():
    rng = np.random.default_rng(3)
    p0, p1, q0, q1 = (rng.normal(size=(200, 3)) * 20 for _ in range(4))
    q1[:20] = q0[:20] + (p1[:20] - p0[:20])  # parallel pairs
    j = np.zeros((200, 31, 3))
    j[:, 3], j[:, 4], j[:, 8], j[:, 9] = p0, p1, q0, q1
    exact = md.segment_distance(p0, p1, q0, q1)
    dense = _dense_shin_gap(j)
    assert np.all(exact <= dense + 1e-9) and np.all(dense - exact < 0.6)  # sampling is 1/40 of a segment


def test_one_replant_is_allowed_two_are_not():
    still = np.zeros((120, 2, 3))
    one = still.copy()
    one[50:] += [8.0, 0.0, 0.0]  # squares up once: 8 cm
    two = one.copy()
    two[100:] += [0.0, 0.0, 3.0]  # and moves again
    assert md.motion_with_one_replant(still) == 0.0
    assert md.motion_with_one_replant(one) == 0.0
    assert md.motion_with_one_replant(two) >= 3.0


def test_strafing_shins_do_not_pass_through_each_other(engine):
    seg = {"gait": "walk", "start_cm": 0, "end_cm": 600, "facing": pb.FACING_FIXED, "facing_yaw_rad": np.pi / 2}
    _, r = _run(engine, character([[0, 0], [0, 600]], [seg]))
    gap = _dense_shin_gap(r["joints"])
    assert gap.min() >= 4.0, (gap.min(), int(np.argmin(gap)))  # without the IK's separation: 0.01 cm


def test_a_stand_is_still_and_its_feet_planted(engine):
    segs = [("walk", 0, 300), {"gait": "stand", "start_cm": 300, "end_cm": 300, "stand_seconds": 3}, ("walk", 300, 600)]
    req, r = _run(engine, character([[0, 0], [0, 600]], segs))
    z = r["root"][:, 2]
    arrived = int(np.argmax(z >= 297.0))
    window = slice(arrived + 20, arrived + 170)
    assert abs(np.median(z[window]) - 300.0) <= 3.0  # it stands where it was asked (was 9.2 cm past)
    root = r["root"][window][:, [0, 2]]
    assert np.linalg.norm(root - root[0], axis=1).max() <= 1.0
    row = quality.evaluate("stand", req, engine.animate(req), ik=True)
    assert row["stand_root_drift_cm"] <= 1.0 and row["stand_foot_motion_cm"] <= 1.0, row["stand_foot_motion_cm"]
    # and the feet do not move after the last re-plant: the last 60 frames of the stand
    late = r["joints"][arrived + 110 : arrived + 170][:, list(HEEL + TOE)]
    assert np.linalg.norm(late - late[0], axis=-1).max() <= 1.0


def _jump(engine, height: float = 0.0) -> dict:
    segs = [
        ("jog", 0, 400),
        {"gait": "jump", "start_cm": 400, "end_cm": 550, "jump_height_cm": height},
        ("jog", 550, 900),
    ]
    return _run(engine, character([[0, 0], [0, 900]], segs))[1]


def _rise_and_air(r: dict) -> tuple[float, int]:
    z, j = r["root"][:, 2], r["joints"]
    running = np.median(j[(z > 150) & (z < 300), 0, 1])
    near = (z > 300) & (z < 650)
    feet_up = (j[:, HEEL, 1] > 12.5).all(1) & (j[:, TOE, 1] > 6.0).all(1) & near
    edges = np.flatnonzero(np.diff(np.r_[0, feet_up.astype(np.int8), 0]))
    return float(j[near, 0, 1].max() - running), int((edges[1::2] - edges[::2]).max(initial=0))


def test_a_jump_segment_jumps_on_flat_ground(engine):
    r = _jump(engine)
    rise, air = _rise_and_air(r)
    assert rise >= 15.0 and air >= 8, (rise, air)  # before the virtual obstacle: +1-4 cm, no flight
    pen = metrics.penetration(r["joints"], FlatTerrain(0.0).heights)
    assert pen["max_cm"] <= 0.05  # the obstacle is only shown to the network: the feet land on the ground


def test_jump_height_sets_the_jump(engine):
    low, high = _rise_and_air(_jump(engine, 20.0)), _rise_and_air(_jump(engine, 60.0))
    assert high[0] > low[0] + 5.0 and high[1] > low[1], (low, high)


@pytest.fixture(scope="module")
def scaled_rows(engine):
    rows = {}
    for scale in (0.5, 2.0):
        ch = character([[0, 0], [0, 600 * scale]], [("walk", 0, 600 * scale)])
        ch.scale = scale
        req = pb.AnimateRequest(characters=[ch])
        res = engine.animate(req)
        rows[scale] = (quality.evaluate("scaled", req, res, ik=True), result_arrays(res.characters[0]))
    return rows


def test_a_small_character_is_not_reported_as_penetrating(scaled_rows):
    row, r = scaled_rows[0.5]
    assert row["checks"]["penetr"] and row["penetration_cm"] <= 0.05 * 0.5
    # at the network's clearances (heel 5 cm, toe 2 cm) its feet, 2.5 and 1 cm up, would be "through"
    assert metrics.penetration(r["joints"], FlatTerrain(0.0).heights)["frames_share"] > 0.5


def test_a_large_character_is_not_reported_as_floating(scaled_rows):
    row, _ = scaled_rows[2.0]
    assert row["checks"]["float"], (row["float_cm"], row["float_toe_cm"])
    assert row["float_cm"] > quality.MOCAP_FLOAT["heel"][1] + 1  # above the unscaled band: it would "float"
    assert all(row["checks"][k] is not False for k in ("skate_heel", "skate_toe", "overshoot", "shins", "stand"))
