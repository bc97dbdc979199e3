"""The network's 31-joint skeleton and batched forward kinematics.

The skeleton is ours: names (the order of `rest.bvh`), parents and rest local transforms (translation =
BVH offset x 5.644 cm, rest rotation) come from the PFNN release and ship as `data/skeleton.json`.
All functions take any leading batch shape.
"""

from __future__ import annotations

import dataclasses
import json
from functools import lru_cache
from importlib import resources

import numpy as np

from . import quat

# The joint indices are layout.py's; imported here too because callers know them as the skeleton's.
from .layout import (  # noqa: F401
    FOOT_JOINTS,
    HEEL_L,
    HEEL_R,
    HIP_L,
    HIP_R,
    KNEE_L,
    KNEE_R,
    LEG_JOINTS_END,
    N_JOINTS,
    TOE_L,
    TOE_R,
    WEAK_JOINTS,
)


@dataclasses.dataclass(frozen=True)
class Skeleton:
    """The 31 joints: names, parents, rest local transforms (cm at network scale, quaternions w,x,y,z)."""

    names: tuple[str, ...]
    parents: np.ndarray  # [31] int, -1 for the root
    rest_translation_cm: np.ndarray  # [31,3] local offset from the parent
    rest_rotation: np.ndarray  # [31,4] local rest rotation (w,x,y,z)

    @property
    def bone_lengths_cm(self) -> np.ndarray:
        """`[31]` length of each joint's bone to its parent (0 for the root and joints on their parent)."""
        return np.linalg.norm(self.rest_translation_cm, axis=-1)

    def children(self, j: int) -> list[int]:
        """Indices of the joints whose parent is `j`."""
        return [i for i in range(N_JOINTS) if self.parents[i] == j]

    def rest_global(self) -> tuple[np.ndarray, np.ndarray]:
        """Rest pose global rotations `[31,4]` and positions `[31,3]` (root at the origin of its rest offset)."""
        return forward_kinematics(self, self.rest_translation_cm[0], self.rest_rotation)


@lru_cache(maxsize=1)
def default_skeleton() -> Skeleton:
    """The network's skeleton from the shipped `data/skeleton.json` (loaded once)."""
    data = json.loads(resources.files("pfnn_locomotion").joinpath("data/skeleton.json").read_text())
    return Skeleton(
        names=tuple(data["joint_names"]),
        parents=np.array(data["parents"], np.int64),
        rest_translation_cm=np.array(data["rest_translation_cm"], np.float64),
        rest_rotation=quat.normalize(np.array(data["rest_rotation_wxyz"], np.float64)),
    )


FRAME_BLOCK = 16384


def frame_blocks(n: int, size: int | None = None) -> list[slice]:
    """Slices of `n` frames in blocks of `size` (default `FRAME_BLOCK`): steps over all joints at once
    run block by block so their temporaries stay a few MB however many frames a request has (as fast
    as whole arrays)."""
    size = size or FRAME_BLOCK
    return [slice(a, min(a + size, n)) for a in range(0, n, size)]


def forward_kinematics(
    sk: Skeleton,
    root_position: np.ndarray,
    local_rotation: np.ndarray,
    offsets_cm: np.ndarray | None = None,
    upto: int = N_JOINTS,
) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations `[...,31,4]` and positions `[...,31,3]` (cm) from the root (joint 0) world
    position `[...,3]` (cm) and local rotations `[...,31,4]`; joint 0's local rotation is its global one.

    `offsets_cm` is `[31,3]` or per frame `[...,31,3]`; with `upto=k` only joints 0..k-1 are computed
    (the legs are joints 0-10), the rest of the output is left undefined."""
    local_rotation = np.asarray(local_rotation, np.float64)
    lead = local_rotation.shape[:-2]
    if offsets_cm is None and len(lead) == 1:  # frames `[N,31,4]`: one compiled pass (finish_kernels.fk)
        from . import finish_kernels  # late: the exporters and previews import this module without numba

        n = lead[0]
        # Joint-major memory (returned as `[N,31,4|3]` views): the rows past `upto` are never touched, so their
        # pages are never faulted in (fresh pages cost about as much as the FK itself).
        rot_out, pos_out = np.empty((N_JOINTS, n, 4)), np.empty((N_JOINTS, n, 3))
        root_rows = np.broadcast_to(np.asarray(root_position, np.float64), (n, 3))
        rot_nj, pos_nj = rot_out.transpose(1, 0, 2), pos_out.transpose(1, 0, 2)
        finish_kernels.fk(root_rows, local_rotation, sk.parents, sk.rest_translation_cm, upto, rot_nj, pos_nj)
        return rot_nj, pos_nj
    # Component- and joint-major ([4, 31, ...], frames contiguous): the quaternion maths runs on whole rows.
    # (An array that is a transposed view of component-major memory already is one: no copy.)
    loc = np.moveaxis(local_rotation[..., :upto, :], (-1, -2), (0, 1))
    if loc.ndim < 3 or loc.strides[-1] != loc.itemsize:
        loc = np.ascontiguousarray(loc)
    offsets = None if offsets_cm is None else np.asarray(offsets_cm, np.float64)
    if offsets is not None and offsets.ndim > 2:
        offsets = np.moveaxis(offsets, (-1, -2), (0, 1))
    root = np.moveaxis(np.broadcast_to(root_position, lead + (3,)), -1, 0)
    g_rot, g_pos = forward_kinematics_cmajor(sk, root, loc, offsets, upto)
    assert g_rot is not None  # rotations=True: every joint's global rotation
    return np.moveaxis(g_rot, (0, 1), (-1, -2)), np.moveaxis(g_pos, (0, 1), (-1, -2))


def forward_kinematics_cmajor(
    sk: Skeleton,
    root_position: np.ndarray,
    local_rotation: np.ndarray,
    offsets_cm: np.ndarray | None = None,
    upto: int = N_JOINTS,
    rotations: bool = True,
) -> tuple[np.ndarray | None, np.ndarray]:
    """`forward_kinematics` on component-major arrays: root `[3, ...]`, local rotations `[4, 31|upto, ...]`,
    offsets `[31,3]` or per frame `[3, 31, ...]` -> global rotations `[4, 31, ...]` and positions `[3, 31, ...]`.

    With `rotations=False` only positions are wanted: joints without children get no global rotation
    (their rows are left undefined) and `None` is returned in its place."""
    offsets = sk.rest_translation_cm if offsets_cm is None else np.asarray(offsets_cm, np.float64)
    per_frame = offsets.ndim > 2
    lead = local_rotation.shape[2:]
    g_rot = np.empty((4, N_JOINTS) + lead)
    g_pos = np.empty((3, N_JOINTS) + lead)
    g_rot[:, 0] = local_rotation[:, 0]
    g_pos[:, 0] = root_position
    has_children = np.zeros(N_JOINTS, bool)
    has_children[sk.parents[1:upto]] = True
    for j in range(1, upto):
        p = sk.parents[j]
        if rotations or has_children[j]:
            quat.mul_cmajor(g_rot[:, p], local_rotation[:, j], out=g_rot[:, j])
        off = offsets[:, j] if per_frame else offsets[j]
        if not per_frame and not off.any():
            g_pos[:, j] = g_pos[:, p]  # a joint sitting on its parent
            continue
        quat.rotate_cmajor(g_rot[:, p], off, out=g_pos[:, j])
        g_pos[:, j] += g_pos[:, p]
    return (g_rot if rotations else None), g_pos


def global_to_local(sk: Skeleton, global_rotation: np.ndarray) -> np.ndarray:
    """Local rotations `[...,31,4]` = inverse(parent global) * global; the root keeps its global rotation."""
    g = np.ascontiguousarray(np.moveaxis(np.asarray(global_rotation, np.float64), (-1, -2), (0, 1)))
    return np.moveaxis(global_to_local_cmajor(sk, g), (0, 1), (-1, -2))


def global_to_local_cmajor(sk: Skeleton, g_rot: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """`global_to_local` on component-major rotations `[4, 31, ...]` -> `[4, 31, ...]` (new, or `out`)."""
    local = np.empty(g_rot.shape) if out is None else out
    local[:, 0] = g_rot[:, 0]
    for j in range(1, N_JOINTS):
        out = local[:, j]
        quat.normalize_cmajor(quat.mul_conj_cmajor(g_rot[:, sk.parents[j]], g_rot[:, j], out=out), out=out)
    return local


def fit_rotations_to_positions(sk: Skeleton, global_rotation: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """Adjust the network's global joint rotations so that FK with the skeleton's fixed bone offsets lands
    each single child exactly on its predicted position (bone lengths kept), and rotates multi-child joints
    by the average swing toward their children. Returns corrected global rotations `[...,31,4]`.

    The network predicts positions and rotations separately; they disagree by a few cm. Positions are the
    better signal (they drive contacts), rotations are what a rig needs, so rotations are bent to fit.
    """
    g_rot = np.ascontiguousarray(np.moveaxis(np.asarray(global_rotation, np.float64), (-1, -2), (0, 1)))
    target = np.moveaxis(np.asarray(positions, np.float64), (-1, -2), (0, 1))
    return np.moveaxis(fit_rotations_cmajor(sk, g_rot, target), (0, 1), (-1, -2))


def fit_rotations_cmajor(sk: Skeleton, g_rot: np.ndarray, target: np.ndarray) -> np.ndarray:
    """`fit_rotations_to_positions` on component-major arrays, in place: rotations `[4, 31, ...]` (float64,
    overwritten and returned), positions `[3, 31, ...]`."""
    # FK positions of the joints fitted so far (the root is where the network put it)
    fitted: dict[int, np.ndarray] = {}

    def position(j):
        return fitted[j] if j in fitted else target[:, j]

    parents, long_bone = sk.parents.tolist(), (sk.bone_lengths_cm > 1e-3).tolist()
    for j in range(N_JOINTS):
        kids = [c for c in range(N_JOINTS) if parents[c] == j and long_bone[c]]
        if not kids:
            continue
        parent = sk.parents[j]
        if parent >= 0:
            # Propagate the already-corrected parent so the joint's actual FK position is used.
            off = sk.rest_translation_cm[j]
            fitted[j] = position(parent) + quat.rotate_cmajor(g_rot[:, parent], off) if off.any() else position(parent)
        here = position(j)
        g_j = g_rot[:, j]
        swings = [
            quat.between_cmajor(quat.rotate_cmajor(g_j, sk.rest_translation_cm[c]), target[:, c] - here) for c in kids
        ]
        if len(swings) == 1:
            swing = swings[0]
        else:
            s = np.stack(swings, 0)
            s = s * np.where(np.sum(s * s[:1], 1, keepdims=True) < 0, -1.0, 1.0)
            swing = quat.normalize_cmajor(s.mean(0))
        quat.normalize_cmajor(quat.mul_cmajor(swing, g_j), out=g_j)
    return g_rot
