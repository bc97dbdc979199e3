"""Quaternion maths on scalars (w, x, y, z) for the compiled kernels (`finish_kernels.py`, `ik_kernels.py`): the
same operations, in the same order, as `quat.py`'s component-major arrays."""

from __future__ import annotations

import math

from .jit import njit


@njit(cache=True, nogil=True)
def qmul(aw, ax, ay, az, bw, bx, by, bz):
    """`quat.mul_cmajor` on scalars."""
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@njit(cache=True, nogil=True)
def qrot(w, x, y, z, vx, vy, vz):
    """`quat.rotate_cmajor` on scalars: `v + w t + u x t`, `t = 2 u x v`."""
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx)


@njit(cache=True, nogil=True)
def qnorm_mul(w, x, y, z):
    """`quat.normalize_cmajor`: times the inverse norm."""
    inv = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return w * inv, x * inv, y * inv, z * inv


@njit(cache=True, nogil=True)
def qnorm_div(w, x, y, z):
    """`quat.normalize`: over the norm."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return w / n, x / n, y / n, z / n
