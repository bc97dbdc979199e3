"""Post-processing's per-frame maths as compiled kernels (numba): rotation fitting, forward kinematics and the
two-joint leg solve, one loop over the frames each, every frame's numbers from that frame's inputs alone (so a
character's result never depends on which characters share its finish block).

The numpy versions (`skeleton.py`, `quat.py`, `ik.two_joint`) made about forty passes over `[4, 31, N]`
arrays per step; these make one, in registers. The arithmetic is the numpy code's, operation for operation, with
no fast-math (IEEE, in the written order, no fused multiply-adds), so results differ from it only in the last
bits (numpy's reductions may sum in another order). Cached like `kernels.py` (`NUMBA_CACHE_DIR`, by default
`numba/` in the engine's cache). Skeleton data (parents, offsets, children) are arguments, not globals: the
cache never holds a stale skeleton.
"""

from __future__ import annotations

import math
import os

import numpy as np

from . import weights as _weights

if not os.environ.get("NUMBA_CACHE_DIR"):  # read by numba when it is first imported
    os.environ["NUMBA_CACHE_DIR"] = str(_weights.cache_dir() / "numba")

from numba import njit


@njit(cache=True, nogil=True)
def _qmul(aw, ax, ay, az, bw, bx, by, bz):
    """`quat.mul_cmajor` on scalars."""
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@njit(cache=True, nogil=True)
def _qrot(w, x, y, z, vx, vy, vz):
    """`quat.rotate_cmajor` on scalars: `v + w t + u x t`, `t = 2 u x v`."""
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx)


@njit(cache=True, nogil=True)
def _qnorm_mul(w, x, y, z):
    """`quat.normalize_cmajor`: times the inverse norm."""
    inv = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return w * inv, x * inv, y * inv, z * inv


@njit(cache=True, nogil=True)
def _qnorm_div(w, x, y, z):
    """`quat.normalize`: over the norm."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return w / n, x / n, y / n, z / n


@njit(cache=True, nogil=True)
def fit_local(rot, j_xz, j_y, yaw, parents, rest_t, kid_start, kids, out):
    """Per frame `n`: the network's rotations `rot [N, 31*3]` (float32 exponential maps, relative to the root's
    facing) as quaternions, fitted to the joints (`j_xz [N,31]` complex, `j_y [N,31]`, turned by -yaw into the
    facing frame) as `skeleton.fit_rotations_cmajor` does, made local (`skeleton.global_to_local_cmajor`), the
    root's turned back by `yaw [N]`; written to `out [4, 31, N]`. `kids[kid_start[j]:kid_start[j+1]]` are joint
    j's children with a bone longer than 1e-3 cm."""
    J = parents.shape[0]
    g = np.empty((J, 4))
    tgt = np.empty((J, 3))
    fitted = np.empty((J, 3))
    has = np.zeros(J, np.bool_)
    sw = np.empty(4)
    for n in range(rot.shape[0]):
        e = complex(math.cos(yaw[n]), math.sin(yaw[n]))
        for j in range(J):
            v0, v1, v2 = np.float64(rot[n, 3 * j]), np.float64(rot[n, 3 * j + 1]), np.float64(rot[n, 3 * j + 2])
            nn = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
            if nn < 0.01:
                g[j, 0], g[j, 1], g[j, 2], g[j, 3] = 1.0, v0 * 0.0, v1 * 0.0, v2 * 0.0
            else:
                k = math.sin(nn) / nn
                g[j, 0], g[j, 1], g[j, 2], g[j, 3] = math.cos(nn), v0 * k, v1 * k, v2 * k
            xz = j_xz[n, j] * e
            tgt[j, 0], tgt[j, 1], tgt[j, 2] = xz.real, j_y[n, j], xz.imag
            has[j] = False
        for j in range(J):
            k0, k1 = kid_start[j], kid_start[j + 1]
            if k1 == k0:
                continue
            p = parents[j]
            if p >= 0:
                ox, oy, oz = rest_t[j, 0], rest_t[j, 1], rest_t[j, 2]
                if has[p]:
                    px, py, pz = fitted[p, 0], fitted[p, 1], fitted[p, 2]
                else:
                    px, py, pz = tgt[p, 0], tgt[p, 1], tgt[p, 2]
                if ox != 0.0 or oy != 0.0 or oz != 0.0:
                    rx, ry, rz = _qrot(g[p, 0], g[p, 1], g[p, 2], g[p, 3], ox, oy, oz)
                    px, py, pz = px + rx, py + ry, pz + rz
                fitted[j, 0], fitted[j, 1], fitted[j, 2] = px, py, pz
                has[j] = True
            if has[j]:
                hx, hy, hz = fitted[j, 0], fitted[j, 1], fitted[j, 2]
            else:
                hx, hy, hz = tgt[j, 0], tgt[j, 1], tgt[j, 2]
            gw, gx, gy, gz = g[j, 0], g[j, 1], g[j, 2], g[j, 3]
            s0w = s0x = s0y = s0z = 0.0
            for m in range(k0, k1):
                c = kids[m]
                ux, uy, uz = _qrot(gw, gx, gy, gz, rest_t[c, 0], rest_t[c, 1], rest_t[c, 2])
                vx, vy, vz = tgt[c, 0] - hx, tgt[c, 1] - hy, tgt[c, 2] - hz
                uu = ux * ux + uy * uy + uz * uz
                vv = vx * vx + vy * vy + vz * vz
                qw = math.sqrt(uu * vv)
                qw += ux * vx + uy * vy + uz * vz
                qw, qx, qy, qz = _qnorm_mul(qw, uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx)
                if m == k0:
                    s0w, s0x, s0y, s0z = qw, qx, qy, qz
                    sw[0], sw[1], sw[2], sw[3] = qw, qx, qy, qz
                else:
                    if qw * s0w + qx * s0x + qy * s0y + qz * s0z < 0:
                        qw, qx, qy, qz = -qw, -qx, -qy, -qz
                    sw[0], sw[1], sw[2], sw[3] = sw[0] + qw, sw[1] + qx, sw[2] + qy, sw[3] + qz
            cnt = k1 - k0
            if cnt == 1:
                aw, ax, ay, az = sw[0], sw[1], sw[2], sw[3]
            else:
                aw, ax, ay, az = _qnorm_mul(sw[0] / cnt, sw[1] / cnt, sw[2] / cnt, sw[3] / cnt)
            g[j, 0], g[j, 1], g[j, 2], g[j, 3] = _qnorm_mul(*_qmul(aw, ax, ay, az, gw, gx, gy, gz))
        # local = conj(parent global) * global, normalised; the root keeps its global rotation, turned by yaw
        c, s = math.cos(0.5 * yaw[n]), math.sin(0.5 * yaw[n])
        w, x, y, z = g[0, 0], g[0, 1], g[0, 2], g[0, 3]
        out[0, 0, n], out[1, 0, n], out[2, 0, n], out[3, 0, n] = c * w - s * y, c * x + s * z, c * y + s * w, c * z - s * x
        for j in range(1, J):
            p = parents[j]
            aw, ax, ay, az = g[p, 0], g[p, 1], g[p, 2], g[p, 3]
            bw, bx, by, bz = g[j, 0], g[j, 1], g[j, 2], g[j, 3]
            lw, lx, ly, lz = _qnorm_mul(
                aw * bw + ax * bx + ay * by + az * bz,
                aw * bx - ax * bw - ay * bz + az * by,
                aw * by + ax * bz - ay * bw - az * bx,
                aw * bz - ax * by + ay * bx - az * bw,
            )
            out[0, j, n], out[1, j, n], out[2, j, n], out[3, j, n] = lw, lx, ly, lz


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
            g_rot[n, j, 0], g_rot[n, j, 1], g_rot[n, j, 2], g_rot[n, j, 3] = _qmul(
                pw, px, py, pz, local[n, j, 0], local[n, j, 1], local[n, j, 2], local[n, j, 3]
            )
            ox, oy, oz = rest_t[j, 0], rest_t[j, 1], rest_t[j, 2]
            if ox == 0.0 and oy == 0.0 and oz == 0.0:
                g_pos[n, j, 0], g_pos[n, j, 1], g_pos[n, j, 2] = g_pos[n, p, 0], g_pos[n, p, 1], g_pos[n, p, 2]
            else:
                rx, ry, rz = _qrot(pw, px, py, pz, ox, oy, oz)
                g_pos[n, j, 0], g_pos[n, j, 1], g_pos[n, j, 2] = rx + g_pos[n, p, 0], ry + g_pos[n, p, 1], rz + g_pos[n, p, 2]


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
            g[j, 0], g[j, 1], g[j, 2], g[j, 3] = _qmul(
                pw, px, py, pz, local[n, j, 0], local[n, j, 1], local[n, j, 2], local[n, j, 3]
            )
            ox, oy, oz = rest_t[j, 0], rest_t[j, 1], rest_t[j, 2]
            if ox == 0.0 and oy == 0.0 and oz == 0.0:
                pos[j, 0], pos[j, 1], pos[j, 2] = pos[p, 0], pos[p, 1], pos[p, 2]
            else:
                rx, ry, rz = _qrot(pw, px, py, pz, ox, oy, oz)
                pos[j, 0], pos[j, 1], pos[j, 2] = rx + pos[p, 0], ry + pos[p, 1], rz + pos[p, 2]
        sc = scale[n]
        for j in range(J):
            for c in range(3):
                joints[n, j, c] = np.float32(pos[j, c] * sc + hips[n, c])
            for c in range(4):
                rotations[n, j, c] = np.float32(sign[j] * local[n, j, c])


@njit(cache=True, nogil=True)
def _unit3(x, y, z):
    n = max(math.sqrt(x * x + y * y + z * z), 1e-9)
    return x / n, y / n, z / n


@njit(cache=True, nogil=True)
def _angle3(ux, uy, uz, vx, vy, vz):
    ux, uy, uz = _unit3(ux, uy, uz)
    vx, vy, vz = _unit3(vx, vy, vz)
    return math.acos(min(max(ux * vx + uy * vy + uz * vz, -1.0), 1.0))


@njit(cache=True, nogil=True)
def _axis_angle(ax, ay, az, angle):
    h = 0.5 * angle
    s = math.sin(h)
    return math.cos(h), ax * s, ay * s, az * s


@njit(cache=True, nogil=True)
def two_joint(a, b, c, t, a_gr, b_gr, a_lr, b_lr, eps, hip_out, knee_out):
    """`ik.two_joint` per frame `n`: positions `[N,3]`, rotations `[N,4]` -> the hip's and the knee's local
    rotations into `hip_out`, `knee_out [N,4]` (any strides)."""
    for n in range(a.shape[0]):
        ax_, ay_, az_ = a[n, 0], a[n, 1], a[n, 2]
        bax, bay, baz = b[n, 0] - ax_, b[n, 1] - ay_, b[n, 2] - az_
        bcx, bcy, bcz = b[n, 0] - c[n, 0], b[n, 1] - c[n, 1], b[n, 2] - c[n, 2]
        tax, tay, taz = t[n, 0] - ax_, t[n, 1] - ay_, t[n, 2] - az_
        cax, cay, caz = c[n, 0] - ax_, c[n, 1] - ay_, c[n, 2] - az_
        lab = math.sqrt(bax * bax + bay * bay + baz * baz)
        lcb = math.sqrt(bcx * bcx + bcy * bcy + bcz * bcz)
        lat = min(max(math.sqrt(tax * tax + tay * tay + taz * taz), eps), lab + lcb - eps)
        ac_ab_0 = _angle3(cax, cay, caz, bax, bay, baz)
        ba_bc_0 = _angle3(-bax, -bay, -baz, -bcx, -bcy, -bcz)
        ac_at_0 = _angle3(cax, cay, caz, tax, tay, taz)
        ac_ab_1 = math.acos(min(max((lcb * lcb - lab * lab - lat * lat) / (-2 * lab * lat), -1.0), 1.0))
        ba_bc_1 = math.acos(min(max((lat * lat - lab * lab - lcb * lcb) / (-2 * lab * lcb), -1.0), 1.0))
        x0, y0, z0 = _unit3(cay * baz - caz * bay, caz * bax - cax * baz, cax * bay - cay * bax)
        x1, y1, z1 = cay * taz - caz * tay, caz * tax - cax * taz, cax * tay - cay * tax
        n1 = math.sqrt(x1 * x1 + y1 * y1 + z1 * z1)
        if n1 > 1e-9:
            d = max(n1, 1e-12)
            x1, y1, z1 = x1 / d, y1 / d, z1 / d
        else:
            x1, y1, z1 = x0, y0, z0
        aw, aqx, aqy, aqz = a_gr[n, 0], -a_gr[n, 1], -a_gr[n, 2], -a_gr[n, 3]  # conj
        bw, bqx, bqy, bqz = b_gr[n, 0], -b_gr[n, 1], -b_gr[n, 2], -b_gr[n, 3]
        r0 = _axis_angle(*_qrot(aw, aqx, aqy, aqz, x0, y0, z0), ac_ab_1 - ac_ab_0)
        r1 = _axis_angle(*_qrot(bw, bqx, bqy, bqz, x0, y0, z0), ba_bc_1 - ba_bc_0)
        r2 = _axis_angle(*_qrot(aw, aqx, aqy, aqz, x1, y1, z1), ac_at_0)
        m = _qmul(a_lr[n, 0], a_lr[n, 1], a_lr[n, 2], a_lr[n, 3], r0[0], r0[1], r0[2], r0[3])
        h = _qnorm_div(*_qmul(m[0], m[1], m[2], m[3], r2[0], r2[1], r2[2], r2[3]))
        k = _qnorm_div(*_qmul(b_lr[n, 0], b_lr[n, 1], b_lr[n, 2], b_lr[n, 3], r1[0], r1[1], r1[2], r1[3]))
        for i in range(4):
            hip_out[n, i] = h[i]
            knee_out[n, i] = k[i]


@njit(cache=True, nogil=True)
def _slerp_into(aw, ax, ay, az, bw, bx, by, bz, t, out, n):
    """`quat.slerp_cmajor` of one pair by `t` into `out[n]` (normalised, as it does, even at t = 0)."""
    d = aw * bw + ax * bx + ay * by + az * bz
    if d < 0:
        bw, bx, by, bz = -bw, -bx, -by, -bz
    d = abs(d)
    theta = math.acos(min(max(d, -1.0), 1.0))
    s = math.sin(theta)
    if s < 1e-6:
        wa, wb = 1.0 - t, t
    else:
        wa, wb = math.sin((1.0 - t) * theta) / s, math.sin(t * theta) / s
    q = _qnorm_mul(wa * aw + wb * bw, wa * ax + wb * bx, wa * ay + wb * by, wa * az + wb * bz)
    for c in range(4):
        out[n, c] = q[c]


@njit(cache=True, nogil=True)
def hold_leg(heel, rot, hold, w, fade, heel_out, rot_out):
    """`ik.hold_feet` for one leg of one animation: heel positions `heel [N,3]` and foot rotations `rot [N,4]`
    held as on the first frame of each run of `hold [N]`, blended in and out by `w [N]` (the spread hold) within
    `fade` frames of a run, into `heel_out`, `rot_out` (the frame a blend refers to is the run it is in, else
    the nearer of the last run's start and the next's)."""
    N = hold.shape[0]
    next_start = np.empty(N, np.int64)
    ns = N
    for f in range(N - 1, -1, -1):
        if hold[f] and not (f > 0 and hold[f - 1]):
            ns = f
        next_start[f] = ns
    ps, pe = -1, -1
    for f in range(N):
        if hold[f] and not (f > 0 and hold[f - 1]):
            ps = f
        if hold[f] and not (f < N - 1 and hold[f + 1]):
            pe = f
        inside = ps >= 0 and pe < ps
        gap_prev = f - pe if ps >= 0 else N
        gap_next = next_start[f] - f
        ref = ps if (inside or gap_prev <= gap_next) else next_start[f]
        t = w[f] if (inside or min(gap_prev, gap_next) <= fade) else 0.0
        ref = min(max(ref, 0), N - 1)
        for c in range(3):
            heel_out[f, c] = heel[f, c] + t * (heel[ref, c] - heel[f, c])
        _slerp_into(rot[f, 0], rot[f, 1], rot[f, 2], rot[f, 3], rot[ref, 0], rot[ref, 1], rot[ref, 2], rot[ref, 3], t, rot_out, f)


@njit(cache=True, nogil=True)
def feet_toes(pitch, foot_rot, toe_rest, heel, feet, toes):
    """Per frame and leg (`[N,2,...]`): the foot's world rotation `feet = pitch * foot_rot` and its toe position
    `toes = heel + feet (rest toe offset toe_rest [2,3])`."""
    for n in range(pitch.shape[0]):
        for leg in range(2):
            q = _qmul(pitch[n, leg, 0], pitch[n, leg, 1], pitch[n, leg, 2], pitch[n, leg, 3],
                      foot_rot[n, leg, 0], foot_rot[n, leg, 1], foot_rot[n, leg, 2], foot_rot[n, leg, 3])  # fmt: skip
            v = _qrot(q[0], q[1], q[2], q[3], toe_rest[leg, 0], toe_rest[leg, 1], toe_rest[leg, 2])
            for c in range(4):
                feet[n, leg, c] = q[c]
            for c in range(3):
                toes[n, leg, c] = heel[n, leg, c] + v[c]


@njit(cache=True, nogil=True)
def toe_lift(feet, heel, toe_rest, ground_toe, knee_rot, clearance, max_sine, out):
    """The IK's last step per frame and leg (`[N,2,...]`): the foot `feet` pitched up about the heel `heel` where
    its toe would be less than `clearance` above `ground_toe` (at most to `max_sine` of its length), as local
    rotations under the knee's global `knee_rot` into `out [N,2,4]` (`ik.solve`'s numpy, per frame)."""
    for n in range(feet.shape[0]):
        for leg in range(2):
            fw, fx, fy, fz = feet[n, leg, 0], feet[n, leg, 1], feet[n, leg, 2], feet[n, leg, 3]
            vx, vy, vz = _qrot(fw, fx, fy, fz, toe_rest[leg, 0], toe_rest[leg, 1], toe_rest[leg, 2])
            hy = heel[n, leg, 1]
            ty = hy + vy
            want = max(ty, ground_toe[n, leg] + clearance)
            L = max(math.sqrt(vx * vx + vy * vy + vz * vz), 1e-6)
            horiz = max(math.sqrt(vx * vx + vz * vz), 1e-6)
            angle = 0.0
            if want > ty + 1e-6:
                new_y = min(want - hy, max_sine * L)
                angle = math.atan2(new_y, math.sqrt(max(L * L - new_y * new_y, 1e-9))) - math.atan2(vy, horiz)
            ax, ay, az = _unit3(vy * 0.0 - vz * 1.0, vz * 0.0 - vx * 0.0, vx * 1.0 - vy * 0.0)  # v x up
            r = _axis_angle(ax, ay, az, angle)
            nf = _qmul(r[0], r[1], r[2], r[3], fw, fx, fy, fz)
            kw, kx, ky, kz = knee_rot[n, leg, 0], -knee_rot[n, leg, 1], -knee_rot[n, leg, 2], -knee_rot[n, leg, 3]
            q = _qnorm_div(*_qmul(kw, kx, ky, kz, nf[0], nf[1], nf[2], nf[3]))
            for c in range(4):
                out[n, leg, c] = q[c]


@njit(cache=True, nogil=True)
def leg_offsets(heel, toe, hc, tc, first, fade, off):
    """`ik._leg_offsets` as two passes: the contact intervals (runs of heel or toe contact `hc`, `tc [N]`, split at
    each animation's `first [N]` frame) with their heel-to-toe hand-over, offset at release and the carry of a
    still fading hold into the next, then every frame's offset `off [N,3]` (from `heel`, `toe [N,3]`)."""
    N = heel.shape[0]
    S = np.empty(N, np.int64)
    E = np.empty(N, np.int64)
    H = np.empty(N, np.int64)
    base = np.empty((N, 3))
    carry = np.zeros((N, 3))
    lock = np.empty((N, 3))
    anim = np.empty(N, np.int64)
    a = -1
    for f in range(N):
        if first[f]:
            a += 1
        anim[f] = a
    m = 0
    for f in range(N):
        inc = hc[f] or tc[f]
        if inc and (f == 0 or not (hc[f - 1] or tc[f - 1]) or first[f]):
            S[m] = f
            m += 1
        if inc and (f == N - 1 or not (hc[f + 1] or tc[f + 1]) or first[f + 1]):
            E[m - 1] = f + 1
    for i in range(m):
        s0, e0 = S[i], E[i]
        lift = s0
        while lift < N and hc[lift]:
            lift += 1
        h = min(lift, e0) if hc[s0] else s0
        H[i] = h
        hm1, hcl, e1 = max(h - 1, 0), min(h, N - 1), e0 - 1
        w = 0.0
        if i > 0:
            gap = s0 - E[i - 1]
            if anim[s0] == anim[S[i - 1]] and gap < fade:
                w = max(0.0, 1.0 - (gap + 1) / fade)
        for c in range(3):
            if not s0 < h:
                base[i, c] = toe[s0, c] - toe[e1, c]
            elif e0 > h:
                base[i, c] = toe[hcl, c] + heel[s0, c] - heel[hm1, c] - toe[e1, c]
            else:
                base[i, c] = heel[s0, c] - heel[e1, c]
            if w > 0:
                carry[i, c] = w * (base[i - 1, c] + carry[i - 1, c])
            if s0 < h:
                lock[i, c] = toe[hcl, c] + heel[s0, c] - heel[hm1, c] + carry[i, c]
            else:
                lock[i, c] = toe[s0, c] + carry[i, c]
    k = -1
    for f in range(N):
        while k + 1 < m and S[k + 1] <= f:
            k += 1
        for c in range(3):
            off[f, c] = 0.0
        if k < 0 or anim[f] != anim[S[k]]:
            continue
        if hc[f] or tc[f]:
            if f < H[k]:
                for c in range(3):
                    off[f, c] = heel[S[k], c] + carry[k, c] - heel[f, c]
            else:
                for c in range(3):
                    off[f, c] = lock[k, c] - toe[f, c]
        else:
            d = f - E[k]
            if 0 <= d < fade:
                for c in range(3):
                    off[f, c] = (base[k, c] + carry[k, c]) * (1.0 - (d + 1) / fade)


@njit(cache=True, nogil=True)
def pitch_to_ground(v, rise, weight, max_pitch, max_sine, out):
    """`ik.pitch_to_ground` per row: foot vectors `v [M,3]`, `rise`, `weight [M]` -> rotations `out [M,4]`."""
    for n in range(v.shape[0]):
        vx, vy, vz = v[n, 0], v[n, 1], v[n, 2]
        L = max(math.sqrt(vx * vx + vy * vy + vz * vz), 1e-6)
        old = math.asin(min(max(vy / L, -1.0), 1.0))
        new = math.asin(min(max((vy + rise[n]) / L, -max_sine), max_sine))
        angle = weight[n] * min(max(new - old, -max_pitch), max_pitch)
        ax, ay, az = _unit3(vy * 0.0 - vz * 1.0, vz * 0.0 - vx * 0.0, vx * 1.0 - vy * 0.0)  # v x up
        q = _axis_angle(ax, ay, az, angle)
        for c in range(4):
            out[n, c] = q[c]


@njit(cache=True, nogil=True)
def path_distances(root_xz, path_xz, out):
    """`metrics.path_deviation`'s distances: per frame `f`, the horizontal distance from `root_xz [F,2]` to the
    nearest point of the polyline `path_xz [S,2]`, into `out [F]`."""
    for f in range(root_xz.shape[0]):
        rx, rz = root_xz[f, 0], root_xz[f, 1]
        best = np.inf
        for s in range(path_xz.shape[0] - 1):
            ax, az = path_xz[s, 0], path_xz[s, 1]
            abx, abz = path_xz[s + 1, 0] - ax, path_xz[s + 1, 1] - az
            t = min(max(((rx - ax) * abx + (rz - az) * abz) / max(abx * abx + abz * abz, 1e-12), 0.0), 1.0)
            dx, dz = rx - (ax + t * abx), rz - (az + t * abz)
            best = min(best, math.sqrt(dx * dx + dz * dz))
        out[f] = best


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
