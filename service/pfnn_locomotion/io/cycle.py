"""Loopable gait cycles cut from a run along a long straight path (numpy only; the engine run is the caller's).

A cycle is whole gait cycles (one phase turn = a left and a right step) between two frames a and b of the
steady part of the run where the phase is equal and the pose closest (joint positions in the root frame).
Frames a..b-1 are turned to face +Z; the root's horizontal motion is removed (in place) or kept as a
separate channel; then the seam is closed: the mismatch between frame b and frame a (hips position and
every joint's local rotation, as a quaternion) is taken out linearly over the cycle (slerp from identity),
so the last frame leads into the first as frame b-1 led into frame b.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..engine import quat
from ..engine.skeleton import default_skeleton, forward_kinematics
from .motion import Motion

TWO_PI = 2.0 * np.pi


@dataclasses.dataclass
class Cycle:
    """A loop and how well it closes.

    `motion`: the loop (`frame_count` = `start_frame`..`end_frame`-1 of the run); `seam_ratio`: the largest
    joint jump across the loop (last frame -> first) over the largest jump inside it; `seam_jump_cm`,
    `max_jump_cm` those two jumps; `drift_cm`: how far the in-place hips move horizontally in one loop before
    the seam is closed (frame b against frame a); `cycles`: gait cycles in the loop."""

    motion: Motion
    start_frame: int
    end_frame: int
    cycles: int
    seam_ratio: float
    seam_jump_cm: float
    max_jump_cm: float
    drift_cm: float


def _yaw_quat(yaw_rad: float | np.ndarray) -> np.ndarray:
    """Rotation(s) `[...,4]` about +Y by `yaw_rad`."""
    return quat.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.asarray(yaw_rad, np.float64))


def _pose_in_root_frame(joints_cm: np.ndarray, root_cm: np.ndarray, yaw_rad: np.ndarray) -> np.ndarray:
    """`[F,31,3]` joints relative to the root, turned so each frame faces +Z."""
    rel = joints_cm - root_cm[:, None] * np.array([1.0, 0.0, 1.0])
    return quat.rotate(_yaw_quat(-yaw_rad)[:, None], rel)


def find_loop(phase_rad: np.ndarray, pose: np.ndarray, lo: int, hi: int, max_cycles: int = 2) -> tuple[int, int, int]:
    """The frames `(a, b, cycles)` with `lo <= a < b < hi`, b one to `max_cycles` phase turns after a (the
    frame nearest to the exact turn), that minimise the pose distance `|pose[b] - pose[a]|` (sum over
    joints, cm). `phase_rad [F]` wraps at 2 pi; `pose [F,31,3]` joints in the root frame."""
    turns = np.unwrap(phase_rad) / TWO_PI
    best = (np.inf, lo, lo + 1, 1)
    for a in range(lo, hi):
        for n in range(1, max_cycles + 1):
            b = int(np.searchsorted(turns, turns[a] + n))
            if b >= hi:
                break
            if b > a + 1 and abs(turns[b - 1] - turns[a] - n) < abs(turns[b] - turns[a] - n):
                b -= 1
            cost = float(np.linalg.norm(pose[b] - pose[a], axis=-1).sum())
            if cost < best[0]:
                best = (cost, a, b, n)
    return best[1], best[2], best[3]


def seam_stats(joints_cm: np.ndarray) -> tuple[float, float, float]:
    """`(ratio, seam_jump_cm, max_inner_jump_cm)` of a loop `[N,31,3]`: the largest joint jump from the last
    frame to the first against the largest jump between consecutive frames inside the loop."""
    inner = np.linalg.norm(np.diff(joints_cm, axis=0), axis=-1).max()
    seam = np.linalg.norm(joints_cm[0] - joints_cm[-1], axis=-1).max()
    return float(seam / max(inner, 1e-9)), float(seam), float(inner)


def make_cycle(
    arrays: dict, id: str = "cycle", fps: int = 60, root_motion: bool = False, steady=(0.3, 0.9), max_cycles: int = 2
) -> Cycle:
    """A loop from one character's run (`scenes.result_arrays`: root `[F,3]`, yaw `[F]`, joints `[F,31,3]`,
    rot `[F,31,4]`, phase `[F]`, offsets `[31,3]`; cm, radians). The cut is searched in the `steady` share of
    the frames (past the start, before the stop). With `root_motion` the root's forward motion is kept as
    the motion's root channel (from 0, facing +Z); otherwise the loop is in place."""
    root, yaw, joints, rot = arrays["root"], arrays["yaw"], arrays["joints"], arrays["rot"]
    F = len(root)
    lo, hi = int(steady[0] * F), int(steady[1] * F)
    pose = _pose_in_root_frame(joints, root, yaw)
    a, b, n = find_loop(arrays["phase"], pose, lo, hi, max_cycles)
    frames = np.arange(a, b + 1)  # b included: the frame the loop must lead back into
    heading = float(np.angle(np.mean(np.exp(1j * yaw[a:b]))))
    turn = _yaw_quat(-heading)
    ground = root[frames] * np.array([1.0, 0.0, 1.0])
    hips = quat.rotate(turn, joints[frames, 0] - ground)
    travel = quat.rotate(turn, ground - ground[0])
    local = rot[frames].copy()
    local[:, 0] = quat.mul(turn, local[:, 0])
    drift = float(np.linalg.norm((hips[-1] - hips[0])[[0, 2]]))
    # Close the seam: frame N (= b) must equal frame 0; take the mismatch out linearly over the loop.
    N = len(frames) - 1
    t = (np.arange(N + 1) / N)[:, None]
    hips = hips - t * (hips[-1] - hips[0])
    mismatch = quat.mul(local[-1], quat.conj(local[0]))  # local[N] = mismatch * local[0]
    mismatch *= np.where(mismatch[..., :1] < 0, -1.0, 1.0)
    ident = np.broadcast_to(np.array([1.0, 0.0, 0.0, 0.0]), mismatch.shape)
    undo = quat.slerp_cmajor(ident.T[:, :, None], quat.conj(mismatch).T[:, :, None], t[:, 0])  # [4,31,N+1]
    local = quat.normalize(quat.mul(np.moveaxis(undo, (0, 1), (-1, -2)), local))
    root_cm = travel[:N] if root_motion else None
    motion = Motion(
        id=id, fps=fps, hips_cm=hips[:N], local_rot=local[:N], offsets_cm=arrays["offsets"], root_cm=root_cm
    )
    loop_joints = forward_kinematics(default_skeleton(), hips[:N], local[:N], arrays["offsets"])[1]
    ratio, seam, inner = seam_stats(loop_joints)
    return Cycle(motion, a, b, n, ratio, seam, inner, drift)
