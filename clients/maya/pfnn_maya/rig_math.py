"""Maya joint maths in pure Python (no numpy, no maya): Euler angles in Maya's six rotate orders, the
joint-orient split of a local rotation, and Euler continuity over time.

Maya composes a joint's local transform (row vectors) as `S * RA * R * JO * T`. With column vectors and
quaternions that is `q_local = q_jo * q_r * q_ra`, so the value to key on `rotate` is
`q_r = inverse(q_jo) * q_local * inverse(q_ra)`. A rotate order names the axis applied first: `xyz` is
`M = Rz * Ry * Rx` in column form. `jointOrient` and `rotateAxis` are always in `xyz` order.

Quaternions are `(w, x, y, z)` tuples, matrices are 3x3 lists of rows acting on column vectors, angles
are radians. Quaternion primitives come from the shared client core (`pfnn_locomotion.client.rotations`).
"""

from __future__ import annotations

import math

from pfnn_locomotion.client.rotations import IDENTITY, quat_conj, quat_mul, quat_to_matrix3

# Maya's `rotateOrder` enum: index -> the axes in the order they are applied.
ROTATE_ORDERS = ("xyz", "yzx", "zxy", "xzy", "yxz", "zyx")
_AXIS = {"x": 0, "y": 1, "z": 2}


def quat_from_euler(angles_rad, order="xyz"):
    """Euler `(rx, ry, rz)` (radians, per axis, not per order) applied in `order` -> quaternion."""
    q = IDENTITY
    for axis in order:
        i = _AXIS[axis]
        h = 0.5 * angles_rad[i]
        e = [0.0, 0.0, 0.0]
        e[i] = math.sin(h)
        q = quat_mul((math.cos(h), e[0], e[1], e[2]), q)
    return q


def euler_from_quat(q, order="xyz"):
    """Quaternion -> Euler `(rx, ry, rz)` radians for Maya rotate order `order` (first-applied axis first).
    Middle angle in [-pi/2, pi/2]; at gimbal lock the last axis takes 0."""
    m = quat_to_matrix3(q)
    i, j, k = (_AXIS[a] for a in order)
    s = 1.0 if (j - i) % 3 == 1 else -1.0  # +1 for the cyclic orders xyz, yzx, zxy
    sin_b = max(-1.0, min(1.0, -s * m[k][i]))
    b = math.asin(sin_b)
    if abs(sin_b) < 1.0 - 1e-9:
        a = math.atan2(s * m[k][j], m[k][k])
        c = math.atan2(s * m[j][i], m[i][i])
    else:
        a = math.atan2(-s * m[j][k], m[j][j])
        c = 0.0
    out = [0.0, 0.0, 0.0]
    out[i], out[j], out[k] = a, b, c
    return tuple(out)


def _wrap_near(angle, ref):
    return angle + 2.0 * math.pi * round((ref - angle) / (2.0 * math.pi))


def euler_near(angles, previous, order="xyz"):
    """The Euler triple equal (as a rotation) to `angles` that is closest to `previous`: each angle moved
    by whole turns, or the flipped solution `(a+pi, pi-b, c+pi)` when that is closer. Keeps keyed Euler
    curves free of 360-degree jumps."""
    i, j, k = (_AXIS[a] for a in order)
    flipped = [0.0, 0.0, 0.0]
    flipped[i], flipped[j], flipped[k] = angles[i] + math.pi, math.pi - angles[j], angles[k] + math.pi
    best, best_d = None, None
    for cand in (angles, flipped):
        near = tuple(_wrap_near(cand[n], previous[n]) for n in range(3))
        d = sum((near[n] - previous[n]) ** 2 for n in range(3))
        if best_d is None or d < best_d - 1e-12:
            best, best_d = near, d
    return best


def rotate_values(local_rotation, joint_orient_q, rotate_axis_q=IDENTITY):
    """The rotation to key on a joint's `rotate`: `inverse(jo) * local * inverse(ra)` (quaternions)."""
    return quat_mul(quat_mul(quat_conj(joint_orient_q), local_rotation), quat_conj(rotate_axis_q))
