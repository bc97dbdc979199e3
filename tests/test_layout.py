"""engine/layout.py: the named slices tile the network's vectors exactly and the joint names are right."""

import numpy as np

from pfnn_locomotion.engine import layout
from pfnn_locomotion.engine.skeleton import default_skeleton


def _covered(dim, names):
    """How often each element of a `dim` vector is named by the given (non-strided) slices or indices."""
    count = np.zeros(dim, int)
    for name in names:
        part = getattr(layout, name)
        count[part if isinstance(part, slice) else [part]] += 1
    return count


def test_input_slices_tile_the_342_inputs_once():
    parts = [
        "X_TRAJ_X",
        "X_TRAJ_Z",
        "X_TRAJ_DIR_X",
        "X_TRAJ_DIR_Z",
        "X_GAITS",
        "X_JOINT_POS",
        "X_JOINT_VEL",
        "X_HEIGHTS_LEFT",
        "X_HEIGHTS_CENTRE",
        "X_HEIGHTS_RIGHT",
    ]
    assert (_covered(layout.X_DIM, parts) == 1).all()
    assert len(range(layout.X_DIM)[layout.X_GAITS]) == layout.N_GAITS * layout.N_SAMPLES
    assert len(range(layout.X_DIM)[layout.X_HEIGHTS]) == 3 * layout.N_SAMPLES


def test_output_slices_tile_the_311_outputs_once():
    parts = [
        "Y_ROOT_VEL_X",
        "Y_ROOT_VEL_Z",
        "Y_TURN",
        "Y_DPHASE",
        "Y_CONTACTS",
        "Y_FUTURE_X",
        "Y_FUTURE_Z",
        "Y_FUTURE_DIR_X",
        "Y_FUTURE_DIR_Z",
        "Y_JOINT_POS",
        "Y_JOINT_VEL",
        "Y_JOINT_ROT",
    ]
    assert (_covered(layout.Y_DIM, parts) == 1).all()
    assert range(layout.Y_DIM)[layout.Y_ROOT_VEL] == range(layout.Y_ROOT_VEL_X, layout.Y_ROOT_VEL_Z + 1)


def test_per_axis_slices_interleave_the_31_joints():
    for vec, dim in (("X", layout.X_DIM), ("Y", layout.Y_DIM)):
        for block in ("JOINT_POS", "JOINT_VEL"):
            whole = range(dim)[getattr(layout, f"{vec}_{block}")]
            axes = [range(dim)[getattr(layout, f"{vec}_{block}_{a}")] for a in "XYZ"]
            assert all(len(a) == layout.N_JOINTS for a in axes)
            assert sorted(i for a in axes for i in a) == list(whole)
            assert [a[0] for a in axes] == [whole[0], whole[0] + 1, whole[0] + 2]


def test_trajectory_samples_span_one_second_back_to_fifty_frames_ahead():
    off = layout.SAMPLE_OFFSETS
    assert len(off) == layout.N_SAMPLES and off[0] == -layout.INTERNAL_FPS and off[layout.NOW] == 0
    assert list(off[layout.PAST]) == [-60, -50, -40, -30, -20, -10]
    assert list(off[layout.FUTURE]) == [10, 20, 30, 40, 50]


def test_joint_indices_name_the_skeletons_joints():
    names = default_skeleton().names
    expected = {
        "HIPS": "Hips",
        "LEFT_UP_LEG": "LeftUpLeg",
        "LEFT_LEG": "LeftLeg",
        "LEFT_FOOT": "LeftFoot",
        "LEFT_TOE_BASE": "LeftToeBase",
        "RIGHT_UP_LEG": "RightUpLeg",
        "RIGHT_LEG": "RightLeg",
        "RIGHT_FOOT": "RightFoot",
        "RIGHT_TOE_BASE": "RightToeBase",
        "LEFT_SHOULDER": "LeftShoulder",
        "RIGHT_SHOULDER": "RightShoulder",
    }
    assert {k: names[getattr(layout, k)] for k in expected} == expected
    assert len(names) == layout.N_JOINTS
    assert layout.FOOT_JOINTS == (layout.LEFT_FOOT, layout.LEFT_TOE_BASE, layout.RIGHT_FOOT, layout.RIGHT_TOE_BASE)
    assert max(layout.FOOT_JOINTS) < layout.LEG_JOINTS_END <= names.index("LowerBack")
