"""Unit quaternions `(w, x, y, z)` over any leading shape, float64 numpy. Rotations act on column vectors.

Two memory layouts: `[..., 4]` (the public shape) and component-major `[4, ...]` (functions named
`*_cmajor`: each component a contiguous row, about twice as fast in the hot loops). `_cm` elsewhere in the
engine means centimetres."""

from __future__ import annotations

import numpy as np


def normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternions `[..., 4]` from `q [..., 4]`."""
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product `a * b` (apply b, then a) of quaternions `[..., 4]` (broadcasting)."""
    a, b = np.broadcast_arrays(np.asarray(a, np.float64), np.asarray(b, np.float64))
    return np.moveaxis(mul_cmajor(np.moveaxis(a, -1, 0), np.moveaxis(b, -1, 0)), 0, -1)


def mul_cmajor(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Hamilton product `a * b` of component-major arrays `[4, ...]` (each component contiguous: about
    twice as fast as `[..., 4]`, which `mul` wraps)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    if out is None:
        out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[0] = aw * bw - ax * bx - ay * by - az * bz
    out[1] = aw * bx + ax * bw + ay * bz - az * by
    out[2] = aw * by - ax * bz + ay * bw + az * bx
    out[3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def rotate_cmajor(q: np.ndarray, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Rotate component-major vectors `v [3, ...]` (or `v [3]`) by `q [4, ...]`: `v + w t + u x t` with
    `t = 2 u x v`."""
    w, x, y, z = q
    vx, vy, vz = v[0], v[1], v[2]
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    if out is None:
        out = np.empty((3,) + np.broadcast_shapes(w.shape, np.shape(vx)))
    out[0] = vx + w * tx + (y * tz - z * ty)
    out[1] = vy + w * ty + (z * tx - x * tz)
    out[2] = vz + w * tz + (x * ty - y * tx)
    return out


def mul_conj_cmajor(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """`conj(a) * b` for component-major arrays `[4, ...]`: the rotation b relative to a (a's inverse folded
    into the signs, no conjugate copy)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    if out is None:
        out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[0] = aw * bw + ax * bx + ay * by + az * bz
    out[1] = aw * bx - ax * bw - ay * bz + az * by
    out[2] = aw * by + ax * bz - ay * bw - az * bx
    out[3] = aw * bz - ax * by + ay * bx - az * bw
    return out


def yaw_mul_cmajor(yaw_rad: np.ndarray, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """`yaw * q` (`q`, then a rotation by `yaw_rad [...]` about +Y) for component-major `q [4, ...]` -> `[4, ...]`
    (a yaw has only w and y parts); `out` may be `q`."""
    c, s = np.cos(0.5 * yaw_rad), np.sin(0.5 * yaw_rad)
    w, x, y, z = q
    if out is None:
        out = np.empty(np.broadcast_shapes(q.shape, (4,) + np.shape(c)))
    w2, x2 = c * w - s * y, c * x + s * z
    out[2] = c * y + s * w  # y and z first: they read the w and x that `out` may be about to overwrite
    out[3] = c * z - s * x
    out[0], out[1] = w2, x2
    return out


def from_network_expmap_cmajor(v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """`from_network_expmap` for component-major `v [3, ...]` -> `[4, ...]`.

    `(cos|v|, v sin|v|/|v|)` is a unit quaternion up to rounding already, so it is not normalised again."""
    n = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    small = n < 0.01
    if out is None:
        out = np.empty((4,) + n.shape)
    k = np.sin(n)
    k /= np.where(small, 1.0, n)
    k[small] = 0.0
    np.cos(n, out=out[0])
    out[0][small] = 1.0
    np.multiply(v[0], k, out=out[1])
    np.multiply(v[1], k, out=out[2])
    np.multiply(v[2], k, out=out[3])
    return out


def between_cmajor(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The shortest rotation taking direction `u` to direction `v`, component-major `[3, ...]` -> `[4, ...]`
    (no exactly opposite vectors).

    `(|u||v| + u.v, u x v)` is the half-way rotation scaled by `|u||v|`; one normalisation at the end
    replaces normalising u and v first."""
    uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
    q = np.empty((4,) + np.broadcast_shapes(uu.shape, vv.shape))
    np.sqrt(uu * vv, out=q[0])
    q[0] += u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
    q[1] = u[1] * v[2] - u[2] * v[1]
    q[2] = u[2] * v[0] - u[0] * v[2]
    q[3] = u[0] * v[1] - u[1] * v[0]
    return normalize_cmajor(q, out=q)


def normalize_cmajor(q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Unit quaternions from component-major `q [4, ...]` (`out` may be `q`)."""
    inv = 1.0 / np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return np.multiply(q, inv, out=out)


def slerp_cmajor(a: np.ndarray, b: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical interpolation (shortest arc) from `a` to `b` by `t`, component-major `[4, ...]`, `t`
    broadcasting against `[...]`."""
    d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
    b = np.where(d < 0, -b, b)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    near = s < 1e-6
    safe = np.where(near, 1.0, s)
    wa = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    wb = np.where(near, t, np.sin(t * theta) / safe)
    return normalize_cmajor(wa * a + wb * b)


def make_continuous_cmajor(q: np.ndarray, starts=(0,)) -> np.ndarray:
    """Flip signs along time, in place, so consecutive quaternions lie in one hemisphere (no DCC flips).
    `q [4, ..., T]` is component-major with time last and holds several animations back to back, each
    beginning at a frame in `starts`; each animation's first frame keeps its sign."""
    T = q.shape[-1]
    if T < 2:
        return q
    flip = np.zeros(q.shape[1:], bool)
    d = q[0, ..., 1:] * q[0, ..., :-1]
    for c in range(1, 4):
        d += q[c, ..., 1:] * q[c, ..., :-1]
    np.less(d, 0.0, out=flip[..., 1:])
    starts = np.asarray(starts, np.int64)
    flip[..., starts[starts < T]] = False
    # Odd number of flips since the animation's start: negate. XOR-accumulate counts them over everything
    # before too, which the parity at each start cancels.
    odd = np.logical_xor.accumulate(flip, axis=-1)
    counts = np.diff(np.append(starts, T))  # frames per animation (empty ones repeat nothing)
    odd ^= np.repeat(odd[..., np.minimum(starts, T - 1)], counts, axis=-1)
    np.negative(q, out=q, where=odd)
    return q


def conj(q: np.ndarray) -> np.ndarray:
    """The inverse of unit quaternions `[..., 4]` (the conjugate)."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors `v[...,3]` by `q[...,4]` (broadcasting)."""
    q, v = np.asarray(q, np.float64), np.asarray(v, np.float64)
    return np.moveaxis(rotate_cmajor(np.moveaxis(q, -1, 0), np.moveaxis(v, -1, 0)), 0, -1)


def from_axis_angle(axis: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Quaternions `[..., 4]` rotating by `angle [...]` (radians) about unit `axis [..., 3]`."""
    h = 0.5 * np.asarray(angle, np.float64)[..., None]
    return np.concatenate([np.cos(h), axis * np.sin(h)], axis=-1)


def from_network_expmap(v: np.ndarray) -> np.ndarray:
    """The PFNN's rotation output `v[...,3]`: `w = cos|v|, xyz = v sin|v|/|v|`, identity below |v| = 0.01."""
    return np.moveaxis(from_network_expmap_cmajor(np.moveaxis(np.asarray(v, np.float64), -1, 0)), 0, -1)


def to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices `[..., 3, 3]` (acting on column vectors) of unit quaternions `[..., 4]`."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def from_matrix(m: np.ndarray) -> np.ndarray:
    """Rotation matrices `[...,3,3]` to quaternions (Shepperd's method, w >= 0)."""
    m = np.asarray(m, np.float64)
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cands = np.stack(
        [
            np.stack(
                [1 + tr, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1
            ),
            np.stack(
                [
                    m[..., 2, 1] - m[..., 1, 2],
                    1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
                    m[..., 0, 1] + m[..., 1, 0],
                    m[..., 0, 2] + m[..., 2, 0],
                ],
                -1,
            ),
            np.stack(
                [
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 0, 1] + m[..., 1, 0],
                    1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2],
                    m[..., 1, 2] + m[..., 2, 1],
                ],
                -1,
            ),
            np.stack(
                [
                    m[..., 1, 0] - m[..., 0, 1],
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 1, 2] + m[..., 2, 1],
                    1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2],
                ],
                -1,
            ),
        ],
        -2,
    )
    diag = np.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], -1)
    best = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cands, best[..., None, None], -2)[..., 0, :]
    q = normalize(q)
    return q * np.where(q[..., :1] < 0, -1.0, 1.0)
