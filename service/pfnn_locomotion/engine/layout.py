"""The network's vectors and skeleton by name: one table of every index the engine uses.

The layouts are the release's (`pfnn-runtime.md` in shared/docs has the full description and how they were
checked against the weights). Units: centimetres at network scale, radians, one frame = one network step at
`INTERNAL_FPS`. "Local" is the frame of a root: origin at the root, rotated by the inverse of its yaw, so
+Z is the facing and +X the character's left. Per-axis joint slices are strided (`slice(120, 213, 3)` is
every joint's x): the 31 joints' `(x, y, z)` are interleaved.
`tests/test_layout.py` checks that the slices tile both vectors exactly and that the joint indices name the
joints of `data/skeleton.json`.
"""

from __future__ import annotations

import numpy as np

from ..client.contract import INTERNAL_FPS  # noqa: F401  (re-exported: the engine's frame rate)

# ---- sizes
X_DIM, Y_DIM, H_DIM = 342, 311, 512  # input, output, hidden layer width
N_JOINTS = 31
N_GAITS = 6  # gait input blocks (gaits.py names them; the sixth is always 0)

# ---- trajectory samples of the input: 12, one every 10 frames, from one second back to +50 frames
N_SAMPLES = 12
SAMPLE_STEP_FRAMES = 10
SAMPLE_OFFSETS = np.arange(-6, 6) * SAMPLE_STEP_FRAMES  # [12] frames relative to now: -60, -50, ..., +50
PAST = slice(0, 6)  # samples -60..-10
NOW = 6  # the current frame's sample (the root)
FUTURE = slice(7, 12)  # samples +10..+50

# ---- input x [342], every part over the 12 samples unless said
X_TRAJ_X = slice(0, 12)  # trajectory positions, local x (cm)
X_TRAJ_Z = slice(12, 24)  # trajectory positions, local z (cm)
X_TRAJ_DIR_X = slice(24, 36)  # trajectory unit directions, local x
X_TRAJ_DIR_Z = slice(36, 48)  # trajectory unit directions, local z
X_GAITS = slice(48, 120)  # gait weights, 6 blocks of 12 samples: reshape to [N_GAITS, N_SAMPLES]
X_JOINT_POS = slice(120, 213)  # 31 joint positions (x, y, z) local to the previous frame's root (cm)
X_JOINT_POS_X, X_JOINT_POS_Y, X_JOINT_POS_Z = slice(120, 213, 3), slice(121, 213, 3), slice(122, 213, 3)
X_JOINT_VEL = slice(213, 306)  # 31 joint velocities, same frame (cm/frame)
X_JOINT_VEL_X, X_JOINT_VEL_Y, X_JOINT_VEL_Z = slice(213, 306, 3), slice(214, 306, 3), slice(215, 306, 3)
# Terrain heights minus the root height (cm), three blocks of 12: 25 cm along each sample's local +X
# (left), under the sample, 25 cm along its -X (right).
X_HEIGHTS = slice(306, 342)
X_HEIGHTS_LEFT, X_HEIGHTS_CENTRE, X_HEIGHTS_RIGHT = slice(306, 318), slice(318, 330), slice(330, 342)
HEIGHT_SIDE_CM = 25.0

# ---- output y [311]
Y_ROOT_VEL = slice(0, 2)  # root velocity, local (x, z), cm/frame
Y_ROOT_VEL_X, Y_ROOT_VEL_Z = 0, 1
Y_TURN = 2  # root angular velocity about +Y, rad/frame; the root turns by -y[Y_TURN]
Y_DPHASE = 3  # phase change, in turns (times 2 pi, scaled by the gait's stand factor)
Y_CONTACTS = slice(4, 8)  # foot contacts, in the order CONTACT_* below (about 0..1)
# Predicted future trajectory: 6 samples at 0, +10, ..., +50 frames, local to the new root.
Y_FUTURE_X, Y_FUTURE_Z = slice(8, 14), slice(14, 20)
Y_FUTURE_DIR_X, Y_FUTURE_DIR_Z = slice(20, 26), slice(26, 32)
Y_JOINT_POS = slice(32, 125)  # 31 joint positions (x, y, z) local to the current root (cm)
Y_JOINT_POS_X, Y_JOINT_POS_Y, Y_JOINT_POS_Z = slice(32, 125, 3), slice(33, 125, 3), slice(34, 125, 3)
Y_JOINT_VEL = slice(125, 218)  # 31 joint velocities, same frame (cm/frame)
Y_JOINT_VEL_X, Y_JOINT_VEL_Y, Y_JOINT_VEL_Z = slice(125, 218, 3), slice(126, 218, 3), slice(127, 218, 3)
Y_JOINT_ROT = slice(218, 311)  # 31 root-relative rotations `v` (x, y, z): quat (cos|v|, v sin|v| / |v|)

# Columns of the 4 contacts inside Y_CONTACTS.
CONTACT_HEEL_L, CONTACT_TOE_L, CONTACT_HEEL_R, CONTACT_TOE_R = 0, 1, 2, 3
CONTACT_HEELS, CONTACT_TOES = (CONTACT_HEEL_L, CONTACT_HEEL_R), (CONTACT_TOE_L, CONTACT_TOE_R)

# ---- joints (indices into the 31, the order of `rest.bvh` and `data/skeleton.json`)
HIPS = 0
LEFT_UP_LEG, LEFT_LEG, LEFT_FOOT, LEFT_TOE_BASE = 2, 3, 4, 5
RIGHT_UP_LEG, RIGHT_LEG, RIGHT_FOOT, RIGHT_TOE_BASE = 7, 8, 9, 10
LEFT_SHOULDER, RIGHT_SHOULDER = 17, 24
# The roles foot IK and the contacts give them: the network's "heel" is the foot (ankle) joint.
HIP_L, KNEE_L, HEEL_L, TOE_L = LEFT_UP_LEG, LEFT_LEG, LEFT_FOOT, LEFT_TOE_BASE
HIP_R, KNEE_R, HEEL_R, TOE_R = RIGHT_UP_LEG, RIGHT_LEG, RIGHT_FOOT, RIGHT_TOE_BASE
FOOT_JOINTS = (HEEL_L, TOE_L, HEEL_R, TOE_R)  # the joints of the 4 contact outputs, in their order
LEG_JOINTS_END = 11  # joints 0..10 are the hips and both legs (all a foot IK needs)
# Joints that sit on their parent or are finger stubs; they carry almost no weight in training.
WEAK_JOINTS = (1, 6, 11, 14, 17, 21, 22, 23, 24, 28, 29, 30)
