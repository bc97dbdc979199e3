"""The frame loop's per-row maths as compiled kernels (numba): one loop over the rows per stage, each row's
numbers computed from that row's state alone, so a row's result never depends on what else shares the batch.

At batch 1 numpy's per-call overhead (about 1-2 us a call, about a hundred calls a frame) cost more than the
network; these kernels do the same arithmetic in a few calls a frame. Stages (`controller.Controller.step`):
`inputs` (plan look-up, lag, future distances, path samples), `assemble` (the network's input vector but the
heights), `pose` (joints from the network's output, the frame record) and `advance` (root motion, the
projection on the path, the stop clamp, phase, plan clock, history). Facings, terrain heights, jumps and the
start-pose blend stay in numpy (`facing.py`, `jump.py`): they run on some rows only.

No fast-math: every operation is IEEE and in the written order (LLVM contracts nothing into fused
multiply-adds without it), so a row's bits do not depend on whether its loop iteration was vectorised.
Results differ from the numpy loop only in the last bits (numpy's complex multiply uses FMA here).
Compiled once and cached (`cache=True`) through `jit.py`: by default in `numba/<hash of the kernel sources>` of the
engine's cache (`weights.cache_dir`: `PFNN_CACHE`, in the image the /cache volume; the install may be read-only);
the server's warm-up request loads them before it serves.
"""

from __future__ import annotations

import math

import numpy as np

from . import layout
from . import record as frame_record
from .jit import njit

# Compiled kernels keep the values of globals as they were when compiled, and numba's cache follows this file
# alone: so the layout is written out here and checked against `layout.py` and `record.py` at import.
HISTORY = 64  # controller.HISTORY
TWO_PI = 2.0 * math.pi
SAMPLE_STEP, N_SAMPLES, NOW = 10, 12, 6  # trajectory samples: every 10 frames, -60..+50, sample 6 is now
LOOKUP_INT = np.array([0, 10, 20, 30, 40, 50, 1], np.int64)  # plan look-up: now, the 5 future samples, next
N_LOOKUP, N_FUT, N_PAST_NOW = 7, 5, 7
N_GAITS, N_JOINTS = 6, 31
X_TRAJ_X, X_TRAJ_Z, X_DIR_X, X_DIR_Z, X_GAITS, X_JPOS, X_JVEL = 0, 12, 24, 36, 48, 120, 213
Y_VX, Y_VZ, Y_TURN, Y_DPHASE, Y_JPOS, Y_JVEL = 0, 1, 2, 3, 32, 125
R_ROOT, R_ROOT_H, R_YAW, R_JXZ, R_JY, R_PHASE, R_PROGRESS, R_GAIT, R_WIDTH = 0, 2, 3, 4, 66, 97, 98, 99, 105
# Columns of the packed tables (`Controller._packed`): per row ints and floats, per plan frame floats and
# complex values, and the controller's constants.
I_PLAN_LAST, I_PLAN_BASE, I_LAST_IDX, I_LAST_SEG, I_PATH_BASE = range(5)
F_END_CM, F_INV_SPACING, F_SPACING = range(3)
P_DIST, P_GAIN, P_STAND, P_PHASE_GAIN, P_STOP_CM, P_STAND_IN = range(6)
C_STOP_XZ, C_STOP_DIR = range(2)
(
    K_LAG_CM, K_LAG_GAIN, K_CROSS_TRACK, K_BLEND, K_MAX_LATERAL, K_END_ZONE, K_OVERSHOOT, K_ARRIVE_CM,
    K_ARRIVE_FRAMES, K_BACK, K_AHEAD, K_CATCH_UP,
) = range(12)  # fmt: skip
N_CONSTS = K_CATCH_UP + N_FUT
# The controller's per-row state packed by kind, so a kernel call unboxes a few arrays (numba's dispatch costs
# about 0.15 us an argument, more than the maths at batch 1): `Controller`'s named fields are views of these.
# float64 [5,B], complex [2,B], int64 [3,B]; joints complex and float [2,B,31]; history rings [2,B,64].
S_TAU, S_PROGRESS, S_LAG_SUM, S_YAW, S_PHASE = range(5)
SC_ROOT, SC_CROSS = range(2)
SI_WAITED, SI_PATH_IDX, SI_GAIT_Q = range(3)
J_POS, J_VEL = range(2)  # jc: j_xz, v_xz; jf: j_y, v_y
H_XZ, H_DIR = range(2)  # hc: hist_xz, hist_dir
H_H, H_D = range(2)  # hf: hist_h, hist_d
# A frame's scratch (`Controller._scratch`): floats [B,12] the plan's distances (now, the 5 samples, next) and the
# future samples' distances; complex [B,35] the future samples' points and directions, the trajectory's 12
# points and directions, the heading.
W_PLAN_D, W_FUT_D = 0, 7
W_FUT_XZ, W_FUT_DIR, W_TRAJ_XZ, W_TRAJ_DIR, W_E, W_COMPLEX = 0, 5, 10, 22, 34, 35
Y_CONTACTS, N_CONTACTS, Y_ROT, N_ROT = 4, 4, 218, 93  # the record's float32 part: y's contacts, then rotations


def _check_layout() -> None:
    c = frame_record.F64_COLUMNS
    got = (
        (layout.SAMPLE_STEP_FRAMES, layout.N_SAMPLES, layout.NOW, layout.N_GAITS, layout.N_JOINTS),
        tuple(np.r_[0, layout.SAMPLE_OFFSETS[layout.FUTURE], 1]),
        tuple(s.start for s in (layout.X_TRAJ_X, layout.X_TRAJ_Z, layout.X_TRAJ_DIR_X, layout.X_TRAJ_DIR_Z)),
        (layout.X_GAITS.start, layout.X_JOINT_POS.start, layout.X_JOINT_VEL.start, layout.X_JOINT_POS_X.step),
        (layout.Y_ROOT_VEL_X, layout.Y_ROOT_VEL_Z, layout.Y_TURN, layout.Y_DPHASE),
        (layout.Y_JOINT_POS.start, layout.Y_JOINT_VEL.start),
        tuple(c[k][0] for k in ("root", "root_h", "yaw", "j_xz", "j_y", "phase", "progress", "gait")),
        (frame_record.F64_WIDTH,),
        tuple((s.start, s.stop - s.start) for _, s in frame_record.F32_FIELDS),
    )
    want = (
        (SAMPLE_STEP, N_SAMPLES, NOW, N_GAITS, N_JOINTS),
        tuple(LOOKUP_INT),
        (X_TRAJ_X, X_TRAJ_Z, X_DIR_X, X_DIR_Z),
        (X_GAITS, X_JPOS, X_JVEL, 3),
        (Y_VX, Y_VZ, Y_TURN, Y_DPHASE),
        (Y_JPOS, Y_JVEL),
        (R_ROOT, R_ROOT_H, R_YAW, R_JXZ, R_JY, R_PHASE, R_PROGRESS, R_GAIT),
        (R_WIDTH,),
        ((Y_CONTACTS, N_CONTACTS), (Y_ROT, N_ROT)),
    )
    if got != want:
        raise RuntimeError(f"engine/kernels.py is out of date with layout.py/record.py: {got} != {want}")


_check_layout()


@njit(cache=True)
def inputs(sf, sc, row_i, row_f, plan_f, path_seg, k, lookup_idx, scr_f, scr_c):
    """Per row: the plan look-up (`lookup_idx`, the plan's distances in `scr_f`), the lag and its integral (in
    `sf`, in place), the future samples' distances and their eased-path points and unit tangents (complex, in
    `scr_c`), the points moved by CROSS_TRACK of the root's offset from the path."""
    lag_cm = k[K_LAG_CM]
    for b in range(sf.shape[1]):
        t = np.int64(sf[S_TAU, b])
        for c in range(N_LOOKUP):
            i = min(t + LOOKUP_INT[c], row_i[b, I_PLAN_LAST]) + row_i[b, I_PLAN_BASE]
            lookup_idx[b, c] = i
            scr_f[b, W_PLAN_D + c] = plan_f[i, P_DIST]
        gain = plan_f[lookup_idx[b, 0], P_GAIN]
        progress = sf[S_PROGRESS, b]
        d0 = scr_f[b, W_PLAN_D]
        lag = min(max(d0 - progress, -lag_cm), lag_cm)
        lag_sum = min(max(sf[S_LAG_SUM, b] + k[K_LAG_GAIN] * lag, -lag_cm), lag_cm)
        sf[S_LAG_SUM, b] = lag_sum
        lead = lag + lag_sum
        cross = sc[SC_CROSS, b]
        for c in range(N_FUT):
            d = progress + (scr_f[b, W_PLAN_D + 1 + c] - d0) * gain + lead * k[K_CATCH_UP + c]
            scr_f[b, W_FUT_D + c] = d
            gi = min(max(min(d, row_f[b, F_END_CM]) * row_f[b, F_INV_SPACING], 0.0), np.float64(row_i[b, I_LAST_IDX]))
            i0 = min(np.int64(gi), row_i[b, I_LAST_SEG])
            f = gi - i0
            j = i0 + row_i[b, I_PATH_BASE]
            dv = path_seg[j, 2] + path_seg[j, 3] * f
            scr_c[b, W_FUT_XZ + c] = path_seg[j, 0] + path_seg[j, 1] * f - k[K_CROSS_TRACK] * cross
            scr_c[b, W_FUT_DIR + c] = dv / abs(dv)


@njit(cache=True)
def assemble(x, head, scr_c, hc, hf, hist_gait, sf, sc, lookup_idx, plan_gait, jc, jf):
    """Per row: the trajectory (past and now from the history rings at frame `head`, the future samples given,
    in `scr_c`), the heading `exp(i yaw)` (`scr_c`), and the network's input `x` but its heights: the
    trajectory in the root's frame, the gaits, the joints relative to the previous frame's root."""
    prev = (head - 1) % HISTORY
    for b in range(x.shape[0]):
        yaw = sf[S_YAW, b]
        e = complex(math.cos(yaw), math.sin(yaw))
        scr_c[b, W_E] = e
        r = sc[SC_ROOT, b]
        for s in range(N_SAMPLES):
            col = (head + (s - NOW) * SAMPLE_STEP) % HISTORY
            if s < N_PAST_NOW:
                p, d = hc[H_XZ, b, col], hc[H_DIR, b, col]
            else:
                p, d = scr_c[b, W_FUT_XZ + s - N_PAST_NOW], scr_c[b, W_FUT_DIR + s - N_PAST_NOW]
            scr_c[b, W_TRAJ_XZ + s], scr_c[b, W_TRAJ_DIR + s] = p, d
            lp, ld = (p - r) * e, d * e
            x[b, X_TRAJ_X + s], x[b, X_TRAJ_Z + s] = lp.real, lp.imag
            x[b, X_DIR_X + s], x[b, X_DIR_Z + s] = ld.real, ld.imag
            for g in range(N_GAITS):
                if s < N_PAST_NOW:
                    x[b, X_GAITS + g * N_SAMPLES + s] = hist_gait[b, col, g]
                else:
                    x[b, X_GAITS + g * N_SAMPLES + s] = plan_gait[lookup_idx[b, 1 + s - N_PAST_NOW], g]
        pe = 1j / hc[H_DIR, b, prev]  # exp(i*yaw_prev) = 1j / facing
        hx, hh = hc[H_XZ, b, prev], hf[H_H, b, prev]
        for jt in range(N_JOINTS):
            jl, vl = (jc[J_POS, b, jt] - hx) * pe, jc[J_VEL, b, jt] * pe
            c, v = X_JPOS + 3 * jt, X_JVEL + 3 * jt
            x[b, c], x[b, c + 1], x[b, c + 2] = jl.real, jf[J_POS, b, jt] - hh, jl.imag
            x[b, v], x[b, v + 1], x[b, v + 2] = vl.real, jf[J_VEL, b, jt], vl.imag


@njit(cache=True)
def front(
    sf, sc, row_i, row_f, plan_f, path_seg, k, lookup_idx, scr_f, scr_c, x, head, hc, hf, hist_gait, plan_gait, jc, jf
):
    """`inputs` then `assemble` in one call (rows without facing plans: nothing runs between them)."""
    inputs(sf, sc, row_i, row_f, plan_f, path_seg, k, lookup_idx, scr_f, scr_c)
    assemble(x, head, scr_c, hc, hf, hist_gait, sf, sc, lookup_idx, plan_gait, jc, jf)


@njit(cache=True)
def back(
    y, root_h, sf, sc, si, gait_now, jc, jf, lookup_idx, scr_f, scr_c, row_i, row_f, path_xz, plan_f, plan_c,
    plan_gait, hc, hf, hist_gait, head, k, rec, rec32,
):  # fmt: skip
    """Per row, after the network (`y`; `root_h` the root height of the frame, the heading in `scr_c`):
    - joints from `y` in the current root frame, blended (K_BLEND: the previous pose's share) with the previous
      pose moved by its velocities (`jc`, `jf` in place); the frame's record `rec` (float64, `record.pack`'s
      columns) and `rec32` (float32, `record.pack_network`'s) and the root height into the history ring at
      `head`;
    - the root moved by the network's velocity and turned (scaled by the stand factor), projected on the path
      (samples K_BACK before to K_AHEAD after the last projection) and kept within K_MAX_LATERAL of it, its
      advance past the stop in force limited within K_END_ZONE of it, the phase, the plan clock (held for a lag
      or for an arrival before a stand), the gait now, and the next frame of the history rings."""
    blend, max_lateral, overshoot, lag_hold = k[K_BLEND], k[K_MAX_LATERAL], k[K_OVERSHOOT], k[K_LAG_CM]
    new_head = (head + 1) % HISTORY
    back_n, ahead_n = np.int64(k[K_BACK]), np.int64(k[K_AHEAD])
    for b in range(y.shape[0]):
        for c in range(N_CONTACTS):
            rec32[b, c] = y[b, Y_CONTACTS + c]
        for c in range(N_ROT):
            rec32[b, N_CONTACTS + c] = y[b, Y_ROT + c]
        inv = 1.0 / scr_c[b, W_E]
        old, rh = sc[SC_ROOT, b], root_h[b]
        yaw = sf[S_YAW, b]
        hf[H_H, b, head] = rh
        rec[b, R_ROOT], rec[b, R_ROOT + 1], rec[b, R_ROOT_H], rec[b, R_YAW] = old.real, old.imag, rh, yaw
        rec[b, R_PHASE], rec[b, R_PROGRESS] = sf[S_PHASE, b], sf[S_PROGRESS, b]
        for g in range(N_GAITS):
            rec[b, R_GAIT + g] = gait_now[b, g]
        for jt in range(N_JOINTS):
            a, c = Y_JPOS + 3 * jt, Y_JVEL + 3 * jt
            w_xz = complex(np.float64(y[b, a]), np.float64(y[b, a + 2])) * inv + old
            w_y = np.float64(y[b, a + 1]) + rh
            vxz = complex(np.float64(y[b, c]), np.float64(y[b, c + 2])) * inv
            vy = np.float64(y[b, c + 1])
            jxz = (1.0 - blend) * (jc[J_POS, b, jt] + vxz) + blend * w_xz
            jy = (1.0 - blend) * (jf[J_POS, b, jt] + vy) + blend * w_y
            jc[J_POS, b, jt], jf[J_POS, b, jt], jc[J_VEL, b, jt], jf[J_VEL, b, jt] = jxz, jy, vxz, vy
            rec[b, R_JXZ + 2 * jt], rec[b, R_JXZ + 2 * jt + 1], rec[b, R_JY + jt] = jxz.real, jxz.imag, jy
        # --- the root
        gq = si[SI_GAIT_Q, b]
        stand = plan_f[gq, P_STAND]
        new = old + complex(np.float64(y[b, Y_VX]), np.float64(y[b, Y_VZ])) * inv * stand
        yaw = yaw - stand * np.float64(y[b, Y_TURN])
        sf[S_YAW, b] = yaw
        base, last = row_i[b, I_PATH_BASE], row_i[b, I_LAST_IDX]
        best_i, best_d2, best_off = np.int64(0), np.inf, 0j
        path_idx = si[SI_PATH_IDX, b]
        for w in range(-back_n, ahead_n + 1):
            i = min(max(path_idx + w, 0), last)
            off = new - path_xz[i + base]
            d2 = off.real**2 + off.imag**2
            if w == -back_n or d2 < best_d2:  # the first nearest, as argmin
                best_i, best_d2, best_off = i, d2, off
        si[SI_PATH_IDX, b] = best_i
        dist = abs(best_off)
        pull = max(dist - max_lateral, 0.0) / max(dist, 1e-9)
        r = new - best_off * pull
        sc[SC_CROSS, b] = best_off * (1.0 - pull)
        prog = best_i * row_f[b, F_SPACING]
        q = lookup_idx[b, 0]
        if abs(prog - plan_f[q, P_STOP_CM]) < k[K_END_ZONE]:  # near the stop in force: no advance past it
            sxz, sdir = plan_c[q, C_STOP_XZ], plan_c[q, C_STOP_DIR]
            past = ((r - sxz) * sdir.conjugate()).real  # along the stop's tangent
            if past > 0.0:
                was = max(((old - sxz) * sdir.conjugate()).real, 0.0)
                ahead = max(past - was, 0.0)  # this frame's advance past the stop: shrinks to 0 at the limit
                limited = max(was + ahead * max(1.0 - was / overshoot, 0.0), min(past, was))
                r = r - (past - limited) * sdir
        sc[SC_ROOT, b], sf[S_PROGRESS, b] = r, prog
        sf[S_PHASE, b] = (sf[S_PHASE, b] + plan_f[gq, P_PHASE_GAIN] * np.float64(y[b, Y_DPHASE])) % TWO_PI
        # --- the plan clock
        hold = (scr_f[b, W_PLAN_D + N_LOOKUP - 1] - prog) > lag_hold
        waited = si[SI_WAITED, b]
        short = scr_f[b, W_PLAN_D] - prog > k[K_ARRIVE_CM] and waited < k[K_ARRIVE_FRAMES]
        if plan_f[q, P_STAND_IN] > 0.0 and short and not hold:  # a stand comes in short of the stop: the clock waits
            si[SI_WAITED, b] = waited + 1
            hold = True
        if not hold:
            sf[S_TAU, b] += 1.0
        gq = q if hold else lookup_idx[b, N_LOOKUP - 1]
        si[SI_GAIT_Q, b] = gq
        hc[H_XZ, b, new_head], hf[H_D, b, new_head] = r, prog
        hc[H_DIR, b, new_head] = complex(math.sin(yaw), math.cos(yaw))
        for g in range(N_GAITS):
            gait_now[b, g] = plan_gait[gq, g]
            hist_gait[b, new_head, g] = plan_gait[gq, g]


@njit(cache=True)
def spline_coefficients(phase, coef):
    """`weights.catmull_rom_coefficients(phase)` into `coef [B,4]` (float32), per row: the same arithmetic in the
    same order (each column is one basis value, `0.0 + b` as numpy's sum from zeros), in one compiled call (the
    numpy form costs about 180 us at 64 rows)."""
    for b in range(phase.shape[0]):
        s = phase[b] % TWO_PI / TWO_PI * 4.0
        fs = math.floor(s)
        k1, mu = np.int64(fs) % 4, s - fs
        mu2, mu3 = mu * mu, mu * mu * mu
        coef[b, (k1 + 3) % 4] = 0.0 + (-0.5 * mu3 + mu2 - 0.5 * mu)
        coef[b, k1] = 0.0 + (1.5 * mu3 - 2.5 * mu2 + 1.0)
        coef[b, (k1 + 1) % 4] = 0.0 + (-1.5 * mu3 + 2.0 * mu2 + 0.5 * mu)
        coef[b, (k1 + 2) % 4] = 0.0 + (0.5 * mu3 - 0.5 * mu2)


@njit(cache=True)
def bin_coefficients(phase, n, bins, coef):
    """Per row the control-point coefficients of its constant-mode bin of `n` (`network.phase_bin`, the same
    arithmetic): row `bins[bin]` of `weights.bin_spline_matrix()` (float32 `[n, 4]`) into `coef [B,4]`."""
    for b in range(phase.shape[0]):
        i = np.int64(math.floor(phase[b] % TWO_PI / TWO_PI * n)) % n
        for k in range(4):
            coef[b, k] = bins[i, k]


@njit(cache=True)
def phase_groups(phase, n, linear, group, mix):
    """Per row the constant mode's bin of `n` (`network.phase_bin`) or the linear mode's pair and mix
    (`network.linear_mix`: `mix [B,2]` float32 `(1-m, m)`), into `group [B]`; the same arithmetic in the same
    order, one compiled call."""
    for b in range(phase.shape[0]):
        p = phase[b] % TWO_PI
        if linear:
            s = p / TWO_PI * n
            f = math.floor(s)
            group[b] = np.int64(f) % n
            m = s - f
            mix[b, 0], mix[b, 1] = np.float32(1.0 - m), np.float32(m)
        else:
            group[b] = np.int64(math.floor(p / TWO_PI * n)) % n
