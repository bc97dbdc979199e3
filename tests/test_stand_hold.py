"""Standing still (issue 15) on the real weights: the root holds its ground position once a stand ramps in, and a
settled foot stays put on rough ground; `finish.hold_standing_root` on hand-made frames."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

import quality
from pfnn_locomotion.engine import finish
from pfnn_locomotion.scenes import result_arrays

HEEL_TOE = [4, 5, 9, 10]


def _scene(engine, name: str, weights_dir) -> tuple:
    req = quality.with_ik(quality.load_scenes(engine, [name], weights=weights_dir)[name], True)
    resp = engine.animate(req)
    return quality.evaluate(name, req, resp, ik=True), result_arrays(resp.characters[0])


def test_the_root_holds_when_a_jog_stops(engine, weights_dir):
    row, r = _scene(engine, "jump_flat", weights_dir)
    # Before: the root swayed 3.7 cm sideways while the stand ramped in after the jog, 1.28 cm of it measured.
    assert row["stand_root_drift_cm"] <= 0.5, row["stand_root_drift_cm"]
    assert row["overshoot_cm"] <= 3.0 and row["foot_skate_cm"] <= 0.25
    # The settle's last 40 frames stand fully: the root does not move at all.
    last = r["root"][-40:, [0, 2]]
    assert np.linalg.norm(last - last[0], axis=1).max() <= 0.01


def test_a_settled_foot_stays_put_on_rough_ground(engine, weights_dir):
    row, r = _scene(engine, "rough", weights_dir)
    # Before: contacts flickered 0.5-1 and each re-lock let the left heel swing about its held toe (1.03 cm).
    assert row["stand_foot_motion_cm"] <= 0.5, row["stand_foot_motion_cm"]
    late = r["joints"][-25:][:, HEEL_TOE]  # the left foot settles about 30 frames before the end
    assert np.linalg.norm(late - late[0], axis=-1).max() <= 0.2
    assert (r["contacts"][-25:] == 1.0).all()  # both feet planted, heel and toe


def test_hold_standing_root_scales_the_ramp_in_and_fades_out():
    n = 100
    stand = np.zeros(2 * n)
    stand[10:30] = np.linspace(0.05, 1.0, 20)
    stand[30:60] = 1.0
    stand[60:80] = np.linspace(0.95, 0.0, 20)
    stand[n:] = stand[:n]  # a second character, the same
    root = np.cumsum(np.full(2 * n, 0.5j))  # a root moving 0.5 cm/frame sideways throughout
    ends = np.array([n, 2 * n])
    off = finish.hold_standing_root(root, stand, ends)
    held = root + off
    moves = np.abs(np.diff(held[:n]))
    assert np.allclose(moves[:9], 0.5) and np.allclose(moves[10:29], 0.5 * (1 - stand[11:30]))
    assert np.allclose(off[29:60], off[29]) and abs(off[29]) > 5.0  # held while it stands
    assert np.allclose(off[79:n], 0.0) and np.all(np.abs(np.diff(off[59:80])) <= abs(off[29]) / 19)
    assert np.allclose(off[n:], off[:n])  # nothing carried into the next character


def test_held_feet_never_reach_into_a_neighbouring_animation():
    """Animations concatenated in one block give each the same held feet as alone: the block a character lands
    in (finish works in blocks; a crowd shard makes other blocks) never changes its result. Before, a frame
    fading into a hold could take the previous animation's held heel (sharded crowds differed by that)."""
    from pfnn_locomotion.engine import ik, quat

    rng = np.random.default_rng(3)
    lengths = [40, 30, 50]
    n = sum(lengths)
    heel = rng.normal(0, 50, (n, 2, 3))
    rot = quat.normalize(rng.normal(0, 1, (n, 2, 4)))
    hold = np.zeros((n, 2), bool)
    hold[30:40, 0] = True  # the first animation ends holding its left foot
    hold[43:50, 0] = True  # the second holds it 3 frames after it starts
    hold[75:90, 1] = True
    ends = np.cumsum(lengths)
    bounds = list(zip(ends - lengths, ends))
    h_all, r_all = ik.hold_feet(heel, rot, hold, bounds)
    for a, b in bounds:
        h_one, r_one = ik.hold_feet(heel[a:b], rot[a:b], hold[a:b], [(0, b - a)])
        np.testing.assert_array_equal(h_all[a:b], h_one)
        np.testing.assert_array_equal(r_all[a:b], r_one)
