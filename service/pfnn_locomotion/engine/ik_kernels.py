"""The foot IK's per-frame maths as compiled kernels (numba), beside `finish_kernels.py`'s rotation fitting and
FK: the two-joint leg solve, the foot locks' offsets, the held feet of a stand, the pitch to the ground and the
last toe lift. Each a loop over frames (or over an animation's frames, in order), every frame's numbers from its
own animation alone; the arithmetic is `ik.py`'s numpy, operation for operation, no fast-math, so results differ
from it only in the last bits (`leg_offsets` not at all). Compiled and cached through `jit.py` (the cache is keyed
by every kernel file's source, so the quaternion helpers shared from `quat_scalar.py` never go stale).
"""

from __future__ import annotations

import math

import numpy as np

from .jit import njit
from .quat_scalar import qmul, qnorm_div, qnorm_mul, qrot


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
        p0, p1, p2 = qrot(aw, aqx, aqy, aqz, x0, y0, z0)
        r0 = _axis_angle(p0, p1, p2, ac_ab_1 - ac_ab_0)
        p0, p1, p2 = qrot(bw, bqx, bqy, bqz, x0, y0, z0)
        r1 = _axis_angle(p0, p1, p2, ba_bc_1 - ba_bc_0)
        p0, p1, p2 = qrot(aw, aqx, aqy, aqz, x1, y1, z1)
        r2 = _axis_angle(p0, p1, p2, ac_at_0)
        m = qmul(a_lr[n, 0], a_lr[n, 1], a_lr[n, 2], a_lr[n, 3], r0[0], r0[1], r0[2], r0[3])
        h = qnorm_div(*qmul(m[0], m[1], m[2], m[3], r2[0], r2[1], r2[2], r2[3]))
        k = qnorm_div(*qmul(b_lr[n, 0], b_lr[n, 1], b_lr[n, 2], b_lr[n, 3], r1[0], r1[1], r1[2], r1[3]))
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
    q = qnorm_mul(wa * aw + wb * bw, wa * ax + wb * bx, wa * ay + wb * by, wa * az + wb * bz)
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
        _slerp_into(
            rot[f, 0],
            rot[f, 1],
            rot[f, 2],
            rot[f, 3],
            rot[ref, 0],
            rot[ref, 1],
            rot[ref, 2],
            rot[ref, 3],
            t,
            rot_out,
            f,
        )


@njit(cache=True, nogil=True)
def feet_toes(pitch, foot_rot, toe_rest, heel, feet, toes):
    """Per frame and leg (`[N,2,...]`): the foot's world rotation `feet = pitch * foot_rot` and its toe position
    `toes = heel + feet (rest toe offset toe_rest [2,3])`."""
    for n in range(pitch.shape[0]):
        for leg in range(2):
            q = qmul(pitch[n, leg, 0], pitch[n, leg, 1], pitch[n, leg, 2], pitch[n, leg, 3],
                      foot_rot[n, leg, 0], foot_rot[n, leg, 1], foot_rot[n, leg, 2], foot_rot[n, leg, 3])  # fmt: skip
            v = qrot(q[0], q[1], q[2], q[3], toe_rest[leg, 0], toe_rest[leg, 1], toe_rest[leg, 2])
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
            vx, vy, vz = qrot(fw, fx, fy, fz, toe_rest[leg, 0], toe_rest[leg, 1], toe_rest[leg, 2])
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
            nf = qmul(r[0], r[1], r[2], r[3], fw, fx, fy, fz)
            kw, kx, ky, kz = knee_rot[n, leg, 0], -knee_rot[n, leg, 1], -knee_rot[n, leg, 2], -knee_rot[n, leg, 3]
            q = qnorm_div(*qmul(kw, kx, ky, kz, nf[0], nf[1], nf[2], nf[3]))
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
def spread(values, starts, ends, half, out):
    """`ik._spread` of every animation `starts[k]:ends[k]` of `values [N,C]` (float64) at once, into `out [N,C]`:
    per column a running max then a box filter, both `2*half+1` frames wide, the edges extended by the nearest
    value (scipy.ndimage's `maximum_filter1d` then `uniform_filter1d`, mode "nearest", the box's running sum
    in its order of operations: the same bits); animations shorter than 3 frames are copied."""
    size = 2 * half + 1
    C = values.shape[1]
    for k in range(starts.shape[0]):
        a, e = starts[k], ends[k]
        n = e - a
        if n < 3:
            for f in range(a, e):
                for c in range(C):
                    out[f, c] = values[f, c]
            continue
        ext = np.empty(n + 2 * half)
        mx = np.empty(n + 2 * half)
        for c in range(C):
            for i in range(n + 2 * half):
                ext[i] = values[a + min(max(i - half, 0), n - 1), c]
            for i in range(n):
                m = ext[i]
                for w in range(1, size):
                    m = max(m, ext[i + w])
                mx[half + i] = m
            for i in range(half):
                mx[i] = mx[half]
                mx[half + n + i] = mx[half + n - 1]
            tmp = 0.0
            for w in range(size):
                tmp += mx[w]
            out[a, c] = tmp / size
            for i in range(1, n):
                tmp += mx[i + size - 1] - mx[i - 1]
                out[a + i, c] = tmp / size


@njit(cache=True, nogil=True)
def rotate(q, v, out):
    """`quat.rotate` per row: vectors `v [M,3]` rotated by `q [M,4]` into `out [M,3]` (`quat_scalar.qrot`: the same
    operations in the same order as the numpy form, so the same bits)."""
    for m in range(q.shape[0]):
        out[m, 0], out[m, 1], out[m, 2] = qrot(q[m, 0], q[m, 1], q[m, 2], q[m, 3], v[m, 0], v[m, 1], v[m, 2])


@njit(cache=True, nogil=True)
def ground_pitch(heel_y, v, ground_heel, ground_toe, ground_ref, planted, gain, max_pitch, max_sine, pitch, v_p):
    """One pass of `ik.solve`'s ground following per frame `n` and leg: the planted heel's and toe's heights over
    the ground the network assumed (`ik._planted_heights`, `gain` its NETWORK_TERRAIN_GAIN), the rise of the ground
    line from heel to toe (`ground_heel`, `ground_toe [N,2]`), the foot vector `v [N,2,3]` pitched to it by
    `planted [N,2]` (`pitch_to_ground`) into `pitch [N,2,4]` and the pitched vector into `v_p [N,2,3]`; the numpy
    form's operations in its order (the same bits)."""
    for n in range(v.shape[0]):
        gr = ground_ref[n]
        for leg in range(2):
            vx, vy, vz = v[n, leg, 0], v[n, leg, 1], v[n, leg, 2]
            gh, gt, hy = ground_heel[n, leg], ground_toe[n, leg], heel_y[n, leg]
            heel_up = hy - (gr + gain * (gh - gr))
            toe_up = (hy + vy) - (gr + gain * (gt - gr))
            rise = gt + toe_up - gh - heel_up - vy
            L = max(math.sqrt(vx * vx + vy * vy + vz * vz), 1e-6)
            old = math.asin(min(max(vy / L, -1.0), 1.0))
            new = math.asin(min(max((vy + rise) / L, -max_sine), max_sine))
            angle = planted[n, leg] * min(max(new - old, -max_pitch), max_pitch)
            ax, ay, az = _unit3(vy * 0.0 - vz * 1.0, vz * 0.0 - vx * 0.0, vx * 1.0 - vy * 0.0)  # v x up
            w, x, y, z = _axis_angle(ax, ay, az, angle)
            pitch[n, leg, 0], pitch[n, leg, 1], pitch[n, leg, 2], pitch[n, leg, 3] = w, x, y, z
            v_p[n, leg, 0], v_p[n, leg, 1], v_p[n, leg, 2] = qrot(w, x, y, z, vx, vy, vz)


@njit(cache=True, nogil=True)
def plant_lift(heel_y, v, target_heel, target_toe, ground_heel, ground_toe, ground_ref, planted, gain, heel_clear,
               toe_clear, lift):  # fmt: skip
    """`ik.solve`'s vertical move of the targets per frame `n` and leg: a planted foot's heel and toe targets
    (`target_heel`, `target_toe [N,2,3]`, their heights moved in place) take the lower of the two moves that keep
    each joint's animated height over its ground (`ik._planted_heights`, `gain` its NETWORK_TERRAIN_GAIN), times
    `planted [N,2]`; then the lift `lift [N,2]` that keeps them `heel_clear`, `toe_clear` above their ground
    (before its spread). The numpy form's operations in its order."""
    for n in range(v.shape[0]):
        gr = ground_ref[n]
        for leg in range(2):
            gh, gt, hy = ground_heel[n, leg], ground_toe[n, leg], heel_y[n, leg]
            heel_up = hy - (gr + gain * (gh - gr))
            toe_up = (hy + v[n, leg, 1]) - (gr + gain * (gt - gr))
            a = gh + heel_up - target_heel[n, leg, 1]
            b = gt + toe_up - target_toe[n, leg, 1]
            delta = planted[n, leg] * (a if a <= b else b)
            th = target_heel[n, leg, 1] + delta
            tt = target_toe[n, leg, 1] + delta
            target_heel[n, leg, 1], target_toe[n, leg, 1] = th, tt
            c, d = gh + heel_clear - th, gt + toe_clear - tt
            m = c if c >= d else d
            lift[n, leg] = m if m >= 0.0 else 0.0
