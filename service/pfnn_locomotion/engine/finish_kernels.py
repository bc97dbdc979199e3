"""Post-processing's per-frame maths as compiled kernels (numba): rotation fitting, forward kinematics (the IK's
and the last one, written straight into the float32 results) and the path deviation of the quality report; the
foot IK's are in `ik_kernels.py`. One loop over the frames each, every frame's numbers from that frame's inputs
alone, so a character's result never depends on which characters share its finish block.

The numpy versions (`skeleton.py`, `quat.py`) made about forty passes over `[4, 31, N]` arrays per step, each
with fresh temporaries (a fresh page costs about 1 us per 4 KB on these machines); these make one, in
registers. The arithmetic is the numpy code's, operation for operation, with no fast-math (IEEE, in the written
order, no fused multiply-adds), so results differ from it only in the last bits (numpy's reductions may sum in
another order). Compiled and cached through `jit.py` (by default `numba/<sources hash>` in the engine's cache).
Skeleton data (parents, offsets, children) are arguments, not globals: the cache never holds a stale skeleton.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import njit
from .quat_scalar import qmul, qrot


@njit(cache=True, nogil=True)
def _sincos_poly(x):
    """`_sincos`'s series, for `0 <= x <= 3.2` (no branch: loops over frames calling it vectorise)."""
    h = 0.5 * x
    z = h * h  # Horner in h^2: sin h up to h^17, cos h up to h^18
    s = 1 / 6227020800 + z * (-1 / 1307674368000 + z * (1 / 355687428096000))
    s = 1.0 + z * (-1 / 6 + z * (1 / 120 + z * (-1 / 5040 + z * (1 / 362880 + z * (-1 / 39916800 + z * s)))))
    c = 1 / 479001600 + z * (-1 / 87178291200 + z * (1 / 20922789888000 + z * (-1 / 6402373705728000)))
    c = 1.0 + z * (-1 / 2 + z * (1 / 24 + z * (-1 / 720 + z * (1 / 40320 + z * (-1 / 3628800 + z * c)))))
    s = s * h
    return 2.0 * s * c, c * c - s * s


@njit(cache=True, nogil=True)
def _sincos(x):
    """`(sin x, cos x)` for `0 <= x <= 3.2` from the Taylor series of the half angle (remainder below 5e-14)
    and the double-angle formulas, within 1e-13 of libm's; about five times faster than its two scalar calls,
    which were two fifths of the rotation fitting. Larger angles go to libm."""
    if x > 3.2:
        return math.sin(x), math.cos(x)
    return _sincos_poly(x)


@njit(cache=True, nogil=True, error_model="numpy")
def _qnorm_mul(w, x, y, z):
    """`quat_scalar.qnorm_mul` (the same operations) without Python's zero-division check, which keeps a loop from
    vectorising (`fit_local`'s divisors are norms of unit-scale quaternions, never zero)."""
    inv = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return w * inv, x * inv, y * inv, z * inv


FIT_CHUNK = 64  # frames fitted together, joint by joint (the working arrays stay in L1/L2)


@njit(cache=True, nogil=True, error_model="numpy")
def fit_local(rot, j_xz, j_y, yaw, parents, rest_t, kid_start, kids, out):
    """Per frame `n`: the network's rotations `rot [N, 31*3]` (float32 exponential maps, relative to the root's
    facing) as quaternions, fitted to the joints (`j_xz [N,31]` complex, `j_y [N,31]`, turned by -yaw into the
    facing frame) as `skeleton.fit_rotations_cmajor` does, made local (`skeleton.global_to_local_cmajor`), the
    root's turned back by `yaw [N]`; written to `out [N, 31, 4]`. `kids[kid_start[j]:kid_start[j+1]]` are joint
    j's children with a bone longer than 1e-3 cm.

    Frames go in chunks of FIT_CHUNK, each stage joint by joint over the chunk's frames (each frame's numbers its
    own, in the same operations as one frame at a time: the same bits), so the loops over frames vectorise (AVX2,
    no fast-math: every lane is the scalar IEEE arithmetic); branches are selects, the rare angle past 3.2 rad
    goes to libm after the vector loop. About 0.6-0.75x the time of the frame-at-a-time loop."""
    J = parents.shape[0]
    N = rot.shape[0]
    C = FIT_CHUNK
    G = np.empty((J, 4, C))
    TG = np.empty((J, 3, C))
    FT = np.empty((J, 3, C))
    SW = np.empty((4, C))
    S0 = np.empty((4, C))
    NN = np.empty(C)
    ER = np.empty(C)
    EI = np.empty(C)
    has = np.zeros(J, np.bool_)
    for j in range(J):
        has[j] = kid_start[j + 1] > kid_start[j] and parents[j] >= 0
    for n0 in range(0, N, C):
        c = min(C, N - n0)
        for i in range(c):
            ER[i] = math.cos(yaw[n0 + i])
            EI[i] = math.sin(yaw[n0 + i])
        for j in range(J):
            for i in range(c):
                n = n0 + i
                v0, v1, v2 = np.float64(rot[n, 3 * j]), np.float64(rot[n, 3 * j + 1]), np.float64(rot[n, 3 * j + 2])
                nn = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
                NN[i] = nn
                sn, cs = _sincos_poly(nn)
                k = sn / nn
                small = nn < 0.01
                G[j, 0, i] = 1.0 if small else cs
                G[j, 1, i] = v0 * 0.0 if small else v0 * k
                G[j, 2, i] = v1 * 0.0 if small else v1 * k
                G[j, 3, i] = v2 * 0.0 if small else v2 * k
                a = j_xz[n, j]
                ar, ai = a.real, a.imag
                TG[j, 0, i] = ar * ER[i] - ai * EI[i]
                TG[j, 1, i] = j_y[n, j]
                TG[j, 2, i] = ar * EI[i] + ai * ER[i]
            for i in range(c):
                nn = NN[i]
                if nn > 3.2:
                    n = n0 + i
                    sn, cs = math.sin(nn), math.cos(nn)
                    k = sn / nn
                    G[j, 0, i], G[j, 1, i], G[j, 2, i], G[j, 3, i] = (
                        cs,
                        np.float64(rot[n, 3 * j]) * k,
                        np.float64(rot[n, 3 * j + 1]) * k,
                        np.float64(rot[n, 3 * j + 2]) * k,
                    )
        for j in range(J):
            k0, k1 = kid_start[j], kid_start[j + 1]
            if k1 == k0:
                continue
            p = parents[j]
            if p >= 0:
                ox, oy, oz = rest_t[j, 0], rest_t[j, 1], rest_t[j, 2]
                src = FT if has[p] and p < j else TG  # fitted already (parents come first in the skeleton)
                moved = ox != 0.0 or oy != 0.0 or oz != 0.0
                for i in range(c):
                    px, py, pz = src[p, 0, i], src[p, 1, i], src[p, 2, i]
                    if moved:
                        rx, ry, rz = qrot(G[p, 0, i], G[p, 1, i], G[p, 2, i], G[p, 3, i], ox, oy, oz)
                        px, py, pz = px + rx, py + ry, pz + rz
                    FT[j, 0, i], FT[j, 1, i], FT[j, 2, i] = px, py, pz
            hs = FT if has[j] else TG
            for m in range(k0, k1):
                cc = kids[m]
                cx, cy, cz = rest_t[cc, 0], rest_t[cc, 1], rest_t[cc, 2]
                for i in range(c):
                    gw, gx, gy, gz = G[j, 0, i], G[j, 1, i], G[j, 2, i], G[j, 3, i]
                    ux, uy, uz = qrot(gw, gx, gy, gz, cx, cy, cz)
                    vx, vy, vz = TG[cc, 0, i] - hs[j, 0, i], TG[cc, 1, i] - hs[j, 1, i], TG[cc, 2, i] - hs[j, 2, i]
                    uu = ux * ux + uy * uy + uz * uz
                    vv = vx * vx + vy * vy + vz * vz
                    qw = math.sqrt(uu * vv)
                    qw += ux * vx + uy * vy + uz * vz
                    qw, qx, qy, qz = _qnorm_mul(qw, uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx)
                    if m == k0:
                        S0[0, i], S0[1, i], S0[2, i], S0[3, i] = qw, qx, qy, qz
                        SW[0, i], SW[1, i], SW[2, i], SW[3, i] = qw, qx, qy, qz
                    else:
                        neg = qw * S0[0, i] + qx * S0[1, i] + qy * S0[2, i] + qz * S0[3, i] < 0
                        qw, qx, qy, qz = (-qw, -qx, -qy, -qz) if neg else (qw, qx, qy, qz)
                        SW[0, i], SW[1, i], SW[2, i], SW[3, i] = (
                            SW[0, i] + qw,
                            SW[1, i] + qx,
                            SW[2, i] + qy,
                            SW[3, i] + qz,
                        )
            cnt = k1 - k0
            for i in range(c):
                if cnt == 1:
                    aw, ax, ay, az = SW[0, i], SW[1, i], SW[2, i], SW[3, i]
                else:
                    aw, ax, ay, az = _qnorm_mul(SW[0, i] / cnt, SW[1, i] / cnt, SW[2, i] / cnt, SW[3, i] / cnt)
                gw, gx, gy, gz = G[j, 0, i], G[j, 1, i], G[j, 2, i], G[j, 3, i]
                G[j, 0, i], G[j, 1, i], G[j, 2, i], G[j, 3, i] = _qnorm_mul(*qmul(aw, ax, ay, az, gw, gx, gy, gz))
        for i in range(c):
            n = n0 + i
            cr, sr = math.cos(0.5 * yaw[n]), math.sin(0.5 * yaw[n])
            w, x, y, z = G[0, 0, i], G[0, 1, i], G[0, 2, i], G[0, 3, i]
            out[n, 0, 0], out[n, 0, 1], out[n, 0, 2], out[n, 0, 3] = (
                cr * w - sr * y,
                cr * x + sr * z,
                cr * y + sr * w,
                cr * z - sr * x,
            )
        for j in range(1, J):
            p = parents[j]
            for i in range(c):
                aw, ax, ay, az = G[p, 0, i], G[p, 1, i], G[p, 2, i], G[p, 3, i]
                bw, bx, by, bz = G[j, 0, i], G[j, 1, i], G[j, 2, i], G[j, 3, i]
                lw, lx, ly, lz = _qnorm_mul(
                    aw * bw + ax * bx + ay * by + az * bz,
                    aw * bx - ax * bw - ay * bz + az * by,
                    aw * by + ax * bz - ay * bw - az * bx,
                    aw * bz - ax * by + ay * bx - az * bw,
                )
                n = n0 + i
                out[n, j, 0], out[n, j, 1], out[n, j, 2], out[n, j, 3] = lw, lx, ly, lz


@njit(cache=True, nogil=True)
def fk(root, local, parents, rest_t, upto, g_rot, g_pos):
    """Forward kinematics per frame `n` (`skeleton.forward_kinematics_cmajor`): root positions `root [N,3]`,
    local rotations `local [N,>=upto,4]` -> global rotations `g_rot [N,31,4]` and positions `g_pos [N,31,3]`
    of joints `0..upto-1` (any strides: component-major arrays come as transposed views)."""
    for n in range(local.shape[0]):
        for c in range(4):
            g_rot[n, 0, c] = local[n, 0, c]
        for c in range(3):
            g_pos[n, 0, c] = root[n, c]
        for j in range(1, upto):
            p = parents[j]
            pw, px, py, pz = g_rot[n, p, 0], g_rot[n, p, 1], g_rot[n, p, 2], g_rot[n, p, 3]
            g_rot[n, j, 0], g_rot[n, j, 1], g_rot[n, j, 2], g_rot[n, j, 3] = qmul(
                pw, px, py, pz, local[n, j, 0], local[n, j, 1], local[n, j, 2], local[n, j, 3]
            )
            ox, oy, oz = rest_t[j, 0], rest_t[j, 1], rest_t[j, 2]
            if ox == 0.0 and oy == 0.0 and oz == 0.0:
                g_pos[n, j, 0], g_pos[n, j, 1], g_pos[n, j, 2] = g_pos[n, p, 0], g_pos[n, p, 1], g_pos[n, p, 2]
            else:
                rx, ry, rz = qrot(pw, px, py, pz, ox, oy, oz)
                g_pos[n, j, 0], g_pos[n, j, 1], g_pos[n, j, 2] = (
                    rx + g_pos[n, p, 0],
                    ry + g_pos[n, p, 1],
                    rz + g_pos[n, p, 2],
                )


@njit(cache=True, nogil=True)
def fk_out(local, first, parents, rest_t, scale, hips, joints, rotations):
    """The finish's last FK: per frame `n`, joint positions from local rotations `local [N,31,4]` (any strides)
    about a root at 0, times `scale [N]`, plus `hips [N,3]`, into float32 `joints [N,31,3]`; the local rotations
    made continuous along time (`quat.make_continuous_cmajor`: a joint's sign flips where its quaternion and the
    previous frame's have a negative dot product; `first [N]` frames, each animation's first, keep theirs) into
    float32 `rotations [N,31,4]`. (A quaternion's sign changes no FK position, not even in the last bit.)"""
    J = parents.shape[0]
    g = np.empty((J, 4))
    pos = np.empty((J, 3))
    sign = np.ones(J)
    for n in range(local.shape[0]):
        for j in range(J):
            if first[n]:
                sign[j] = 1.0
            else:
                d = local[n, j, 0] * local[n - 1, j, 0]
                for c in range(1, 4):
                    d += local[n, j, c] * local[n - 1, j, c]
                if d < 0.0:
                    sign[j] = -sign[j]
        for c in range(4):
            g[0, c] = local[n, 0, c]
        pos[0, 0] = pos[0, 1] = pos[0, 2] = 0.0
        for j in range(1, J):
            p = parents[j]
            pw, px, py, pz = g[p, 0], g[p, 1], g[p, 2], g[p, 3]
            g[j, 0], g[j, 1], g[j, 2], g[j, 3] = qmul(
                pw, px, py, pz, local[n, j, 0], local[n, j, 1], local[n, j, 2], local[n, j, 3]
            )
            ox, oy, oz = rest_t[j, 0], rest_t[j, 1], rest_t[j, 2]
            if ox == 0.0 and oy == 0.0 and oz == 0.0:
                pos[j, 0], pos[j, 1], pos[j, 2] = pos[p, 0], pos[p, 1], pos[p, 2]
            else:
                rx, ry, rz = qrot(pw, px, py, pz, ox, oy, oz)
                pos[j, 0], pos[j, 1], pos[j, 2] = rx + pos[p, 0], ry + pos[p, 1], rz + pos[p, 2]
        sc = scale[n]
        for j in range(J):
            for c in range(3):
                joints[n, j, c] = np.float32(pos[j, c] * sc + hips[n, c])
            for c in range(4):
                rotations[n, j, c] = np.float32(sign[j] * local[n, j, c])


@njit(cache=True, nogil=True)
def path_distances(root_xz, path_xz, out):
    """`metrics.path_deviation`'s distances: per frame `f`, the horizontal distance from `root_xz [F,2]` to the
    nearest point of the polyline `path_xz [S,2]`, into `out [F]`. The square root is taken of the least squared
    distance (it is monotonic and correctly rounded: the least of the roots, bit for bit), not per segment; the
    segments' vectors and squared lengths are worked out once, not per frame."""
    S = path_xz.shape[0] - 1
    seg = np.empty((max(S, 0), 5))
    for s in range(S):
        ax, az = path_xz[s, 0], path_xz[s, 1]
        abx, abz = path_xz[s + 1, 0] - ax, path_xz[s + 1, 1] - az
        seg[s, 0], seg[s, 1], seg[s, 2], seg[s, 3], seg[s, 4] = ax, az, abx, abz, max(abx * abx + abz * abz, 1e-12)
    for f in range(root_xz.shape[0]):
        rx, rz = root_xz[f, 0], root_xz[f, 1]
        best = np.inf
        for s in range(S):
            ax, az, abx, abz = seg[s, 0], seg[s, 1], seg[s, 2], seg[s, 3]
            t = min(max(((rx - ax) * abx + (rz - az) * abz) / seg[s, 4], 0.0), 1.0)
            dx, dz = rx - (ax + t * abx), rz - (az + t * abz)
            best = min(best, dx * dx + dz * dz)
        out[f] = math.sqrt(best)


_TABLES: dict[int, tuple[object, np.ndarray, np.ndarray]] = {}


def children_table(sk) -> tuple[np.ndarray, np.ndarray]:
    """`(kid_start [J+1], kids)` for `fit_local`: each joint's children with a bone longer than 1e-3 cm (as
    `skeleton.fit_rotations_cmajor` picks them), computed once per skeleton."""
    got = _TABLES.get(id(sk))
    if got is None or got[0] is not sk:
        parents, long_bone = sk.parents.tolist(), (sk.bone_lengths_cm > 1e-3).tolist()
        J = len(parents)
        lists = [[c for c in range(J) if parents[c] == j and long_bone[c]] for j in range(J)]
        start = np.r_[0, np.cumsum([len(k) for k in lists])].astype(np.int64)
        got = _TABLES[id(sk)] = (sk, start, np.array([c for k in lists for c in k], np.int64))
    return got[1], got[2]
