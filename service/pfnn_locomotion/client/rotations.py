"""Rotations and small vector maths in pure Python (no numpy), shared by the DCC clients and `retarget`.

Quaternions are tuples `(w, x, y, z)` acting on column vectors (`a * b` applies b, then a); vectors are
3-tuples; matrices are row-major 3x3 tuples of rows. Lengths are in whatever unit the caller uses (the
retargeting works in service cm). The engine has its own batched numpy versions (`engine/quat.py`,
`engine/ik.py`); these serve one frame at a time in a DCC's Python.
"""

from __future__ import annotations

import math
from collections.abc import MutableSequence, Sequence

Quat = tuple
Vec = Sequence[float]

IDENTITY = (1.0, 0.0, 0.0, 0.0)
_EPS = 0.01  # below this a bone or a reach has no length (cm)


# --------------------------------------------------------------------------------------------- vectors


def vsub(a: Vec, b: Vec) -> tuple:
    """`a - b` of two 3-vectors."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def vadd(a: Vec, b: Vec) -> tuple:
    """`a + b` of two 3-vectors."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def vnorm(v: Vec) -> float:
    """Euclidean length of a 3-vector."""
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def vmean(points: Sequence[Vec]) -> tuple:
    """Mean of a non-empty list of 3-vectors."""
    n = float(len(points))
    return (sum(p[0] for p in points) / n, sum(p[1] for p in points) / n, sum(p[2] for p in points) / n)


def vcross(a: Vec, b: Vec) -> tuple:
    """Cross product `a x b`."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def vangle(u: Vec, v: Vec) -> float:
    """Angle in radians, in [0, pi], between two non-zero 3-vectors."""
    c = (u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) / (vnorm(u) * vnorm(v))
    return math.acos(max(-1.0, min(1.0, c)))


# ----------------------------------------------------------------------------------------- quaternions


def quat_mul(a: Quat, b: Quat) -> Quat:
    """Hamilton product `a * b` (apply b, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conj(q: Quat) -> Quat:
    """Conjugate, the inverse of a unit quaternion."""
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalize(q: Sequence[float]) -> Quat:
    """`q` scaled to unit length; the identity for a zero quaternion."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if n == 0.0:
        return IDENTITY
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_rotate(q: Quat, v: Vec) -> tuple:
    """The 3-vector `v` rotated by the unit quaternion `q`."""
    w, x, y, z = q
    vx, vy, vz = v
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


def quat_between(u: Vec, v: Vec) -> Quat:
    """The shortest rotation taking direction `u` to direction `v` (both 3-vectors, any length > 0)."""
    nu, nv = vnorm(u), vnorm(v)
    ux, uy, uz = (c / nu for c in u)
    vx, vy, vz = (c / nv for c in v)
    d = ux * vx + uy * vy + uz * vz
    if d < -0.999999:  # opposite: turn half way round any axis perpendicular to u
        ax, ay, az = (0.0, -uz, uy) if abs(ux) < 0.9 else (-uy, ux, 0.0)
        return quat_normalize((0.0, ax, ay, az))
    cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    return quat_normalize((1.0 + d, cx, cy, cz))


def quat_from_axis_angle(axis: Vec, angle_rad: float) -> Quat:
    """Rotation by `angle_rad` about `axis` (a non-zero 3-vector, any length)."""
    s = math.sin(0.5 * angle_rad) / vnorm(axis)
    return (math.cos(0.5 * angle_rad), axis[0] * s, axis[1] * s, axis[2] * s)


def quat_from_yaw(yaw_rad: float) -> Quat:
    """Rotation by `yaw_rad` about service +Y."""
    return (math.cos(0.5 * yaw_rad), 0.0, math.sin(0.5 * yaw_rad), 0.0)


def quat_to_matrix3(q: Quat) -> tuple:
    """Row-major 3x3 rotation matrix (tuple of 3 rows) of a unit quaternion."""
    w, x, y, z = q
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def quat_from_matrix3(m: Sequence[Sequence[float]]) -> Quat:
    """Unit quaternion (w >= 0) of a row-major 3x3 rotation matrix."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    q = quat_normalize(q)
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def make_continuous(qs: MutableSequence[Quat]) -> None:
    """Flip quaternion signs in place so that consecutive ones (a time series `[F]`) lie on one
    hemisphere: keys then interpolate the short way."""
    for i in range(1, len(qs)):
        a, b = qs[i - 1], qs[i]
        if a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] < 0.0:
            qs[i] = (-b[0], -b[1], -b[2], -b[3])


# ------------------------------------------------------------------------------------------------- IK


def two_joint_ik(
    G: MutableSequence[Quat], P: Sequence[Vec], a: int, b: int, c: int, target: Vec, bend_forward: Vec
) -> None:
    """Turn the world rotations `G[a]` (upper bone, head `P[a]`) and `G[b]` (lower, head `P[b]`) so that
    the end `P[c]` reaches `target` (as close as the bone lengths allow), keeping the bend plane; a
    straight limb bends towards `bend_forward`. `G`: world rotations, `P`: world heads (cm), indexed by
    bone. Changes G in place; positions are left to the caller's FK."""
    pa, pb, pc = P[a], P[b], P[c]
    u, v = vsub(pa, pb), vsub(pc, pb)
    lab, lbc = vnorm(u), vnorm(v)
    to_target = vsub(target, pa)
    dist = vnorm(to_target)
    if lab < _EPS or lbc < _EPS or dist < _EPS:
        return
    lat = min(max(dist, abs(lab - lbc) + 1e-4), lab + lbc - 1e-4)
    want = math.acos(max(-1.0, min(1.0, (lab * lab + lbc * lbc - lat * lat) / (2.0 * lab * lbc))))
    n = vcross(u, v)
    if vnorm(n) < 1e-6 * lab * lbc:
        n = vcross(v, bend_forward)
        if vnorm(n) < 1e-9:
            return
    w1 = quat_from_axis_angle(n, want - vangle(u, v))
    pc1 = vadd(pb, quat_rotate(w1, v))
    w2 = quat_between(vsub(pc1, pa), to_target)
    G[a] = quat_mul(w2, G[a])
    G[b] = quat_mul(w2, quat_mul(w1, G[b]))
