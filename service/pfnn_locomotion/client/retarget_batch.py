"""`Retarget.solve` over every frame at once, in numpy: the same maths as `retarget.Retarget.solve` (which
stays the reference, and what Maya runs: its Python has no numpy), one array operation per bone instead of
a Python loop per frame. Blender bundles numpy, so its live updates and Animate key through this: a
643-frame walk on the 31-bone character solves in about 10 ms instead of 400 (`benchmarks/bench_blender.py`).
`tests/test_retarget_batch.py` checks it equals the reference on several rigs and scenes.

Quaternions are `[..., 4]` arrays (w, x, y, z), vectors `[..., 3]`; the leading axis is frames.
"""

from __future__ import annotations

import numpy as np

from . import rig_presets
from .retarget import Retarget, RetargetFrames
from .rotations import _EPS, quat_conj

_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


def qmul(a, b) -> np.ndarray:
    """Hamilton product `a * b` of quaternion arrays `[..., 4]` (or tuples), over broadcast leading axes."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
    )


def qrot(q, v) -> np.ndarray:
    """Vectors `v [..., 3]` rotated by unit quaternions `q [..., 4]`."""
    q = np.asarray(q, np.float64)
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _norm(v: np.ndarray) -> np.ndarray:
    return np.sqrt((v * v).sum(-1))


def _qbetween(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The shortest rotation taking directions `u` onto `v` (`rotations.quat_between`, per row)."""
    u = u / np.maximum(_norm(u), 1e-300)[..., None]
    v = v / np.maximum(_norm(v), 1e-300)[..., None]
    d = (u * v).sum(-1)
    q = np.concatenate([(1.0 + d)[..., None], np.cross(u, v)], -1)
    ux, uy, uz = u[..., 0], u[..., 1], u[..., 2]
    zero = np.zeros_like(ux)
    side = np.where(
        (np.abs(ux) < 0.9)[..., None], np.stack([zero, zero, -uz, uy], -1), np.stack([zero, -uy, ux, zero], -1)
    )
    q = np.where((d < -0.999999)[..., None], side, q)
    n = _norm(q)
    return np.where((n > 0.0)[..., None], q / np.maximum(n, 1e-300)[..., None], [1.0, 0.0, 0.0, 0.0])


def _two_joint_ik(G, P, a: int, b: int, c: int, target: np.ndarray, forward: np.ndarray) -> None:
    """`rotations.two_joint_ik` for every frame: turns `G[a]`, `G[b]` (`[F, 4]`) in place so that `P[c]`
    reaches `target [F, 3]`; frames the reference leaves alone (no length, no bend plane) stay as they are."""
    pa, pb, pc = P[a], P[b], P[c]
    u, v = pa - pb, pc - pb
    lab, lbc = _norm(u), _norm(v)
    to_target = target - pa
    dist = _norm(to_target)
    ok = (lab >= _EPS) & (lbc >= _EPS) & (dist >= _EPS)
    lab_s, lbc_s = np.maximum(lab, _EPS), np.maximum(lbc, _EPS)
    lat = np.minimum(np.maximum(dist, np.abs(lab - lbc) + 1e-4), lab + lbc - 1e-4)
    want = np.arccos(np.clip((lab * lab + lbc * lbc - lat * lat) / (2.0 * lab_s * lbc_s), -1.0, 1.0))
    n = np.cross(u, v)
    straight = _norm(n) < 1e-6 * lab * lbc
    n = np.where(straight[..., None], np.cross(v, forward), n)
    ok &= ~(straight & (_norm(n) < 1e-9))
    now = np.arccos(np.clip((u * v).sum(-1) / (lab_s * lbc_s), -1.0, 1.0))
    half = 0.5 * (want - now)
    axis = n / np.maximum(_norm(n), 1e-300)[..., None]
    w1 = np.concatenate([np.cos(half)[..., None], axis * np.sin(half)[..., None]], -1)
    w2 = _qbetween(pb + qrot(w1, v) - pa, to_target)
    keep = ~ok[..., None]
    G[a] = np.where(keep, G[a], qmul(w2, G[a]))
    G[b] = np.where(keep, G[b], qmul(w2, qmul(w1, G[b])))


def _fk(r: Retarget, G, P, hips_head) -> None:
    """`Retarget._fk` for every frame: unmapped bones' rotations and every bone's head (`G`, `P`: [n, F, .])."""
    rig = r.rig
    for b in r.order:
        p = rig.parents[b]
        if b not in r.bone_joint:
            G[b] = qmul(G[p], r.rest_local[b]) if b in r.under else rig.frames[b]
        if b == r.hips:
            P[b] = hips_head
        elif b in r.under:
            P[b] = P[p] + qrot(G[p], np.asarray(r.offset[b]))
        else:
            P[b] = rig.heads_cm[b]


def continuous(q: np.ndarray) -> np.ndarray:
    """`rotations.make_continuous` along axis 0 of `q [F, ..., 4]`: each quaternion's sign flipped so that
    consecutive ones lie on one hemisphere (a flip carries on to every later frame)."""
    flip = np.ones(q.shape[:-1])
    flip[1:] = np.where((q[1:] * q[:-1]).sum(-1) < 0.0, -1.0, 1.0)
    return q * np.cumprod(flip, 0)[..., None]


def solve(r: Retarget, result, foot_ik: bool = True) -> RetargetFrames:
    """`r.solve(result, foot_ik)` for all frames at once: a `RetargetFrames` whose `local_rotations` is a
    `[keyed bones, F, 4]` array, `hips_head_cm` `[F, 3]` and `heads_cm` `[F, bones, 3]` (the reference's
    nested lists as arrays). ValueError on an incomplete result."""
    sk, rig = r.sk, r.rig
    nj, n = len(sk.names), len(rig.names)
    F = int(result.frame_count)
    rot = np.asarray(result.joint_rotations, np.float64)
    pos = np.asarray(result.joint_positions_cm, np.float64)
    if rot.size != F * nj * 4 or pos.size != F * nj * 3:
        raise ValueError(
            f"result '{result.id}': expected {F} frames of {nj} joints, got "
            f"{rot.size // (4 * nj)} rotations and {pos.size // (3 * nj)} positions"
        )
    rot, pos = rot.reshape(F, nj, 4), pos.reshape(F, nj, 3)
    ups = [sk.names.index(c[0]) for c in rig_presets.LEG_CHAINS]
    ankles = [sk.names.index(c[2]) for c in rig_presets.LEG_CHAINS]
    gn = np.empty((nj, F, 4))
    for j in range(nj):
        gn[j] = rot[:, j] if j == 0 else qmul(gn[sk.parents[j]], rot[:, j])
    G, P = np.empty((n, F, 4)), np.empty((n, F, 3))
    for b, j in r.bone_joint.items():
        G[b] = qmul(gn[j], r.m_const[b])
    _fk(r, G, P, np.zeros(3))
    shift = pos[:, ups].mean(1) - P[[leg[0] for leg in r.legs]].mean(0)
    if foot_ik:
        under = sorted(r.under)
        P[under] += shift
        forward = qrot(qmul(gn[0], quat_conj(sk.rest_global()[0][0])), np.array([0.0, 0.0, 1.0]))
        for (a, k, c), ankle in zip(r.legs, ankles):
            _two_joint_ik(G, P, a, k, c, pos[:, ankle], forward)
    _fk(r, G, P, shift)
    local = np.empty((len(r.keyed), F, 4))
    for i, b in enumerate(r.keyed):
        p = rig.parents[b]
        local[i] = qmul(G[p] * _CONJ, G[b]) if p >= 0 else G[b]
    local = np.moveaxis(continuous(np.moveaxis(local, 1, 0)), 0, 1)
    return RetargetFrames(r.keyed, tuple(rig.names[b] for b in r.keyed), local, P[r.hips], np.moveaxis(P, 1, 0))  # type: ignore[arg-type]
