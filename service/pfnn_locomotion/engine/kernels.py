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
Compiled once and cached (`cache=True`: beside this file, or `NUMBA_CACHE_DIR`); the server's warm-up
request loads them before it serves.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import layout
from . import record as frame_record

HISTORY = 64
TWO_PI = 2.0 * math.pi
# Plan look-up columns: now, the 5 future samples (+10..+50 frames), next frame.
LOOKUP_INT = np.r_[0, layout.SAMPLE_OFFSETS[layout.FUTURE], 1].astype(np.int64)
N_LOOKUP = 7
N_FUT = 5
N_PAST_NOW = 7  # samples -60..-10 and now
N_SAMPLES = layout.N_SAMPLES
N_GAITS = layout.N_GAITS
N_JOINTS = layout.N_JOINTS
X_TRAJ_X, X_TRAJ_Z = layout.X_TRAJ_X.start, layout.X_TRAJ_Z.start
X_DIR_X, X_DIR_Z = layout.X_TRAJ_DIR_X.start, layout.X_TRAJ_DIR_Z.start
X_GAITS = layout.X_GAITS.start
X_JPOS, X_JVEL = layout.X_JOINT_POS.start, layout.X_JOINT_VEL.start
Y_JPOS, Y_JVEL = layout.Y_JOINT_POS.start, layout.Y_JOINT_VEL.start
Y_VX, Y_VZ, Y_TURN, Y_DPHASE = layout.Y_ROOT_VEL_X, layout.Y_ROOT_VEL_Z, layout.Y_TURN, layout.Y_DPHASE
_C = frame_record.F64_COLUMNS
R_ROOT, R_ROOT_H, R_YAW = _C["root"][0], _C["root_h"][0], _C["yaw"][0]
R_JXZ, R_JY, R_PHASE = _C["j_xz"][0], _C["j_y"][0], _C["phase"][0]
R_PROGRESS, R_GAIT = _C["progress"][0], _C["gait"][0]


@njit(cache=True)
def inputs(
    tau, plan_last, plan_base, plan_dist, plan_gain, progress, lag_sum, end_cm, inv_spacing, last_idx, last_seg,
    path_base, path_seg, cross, catch_up, lag_cm, lag_gain, cross_track, lookup_idx, plan_d, fut_d, fut_xz, fut_dir,
):  # fmt: skip
    """Per row: the plan look-up (`lookup_idx`, `plan_d [B,7]`), the lag and its integral (`lag_sum`, in place),
    the future samples' distances `fut_d [B,5]` and their eased-path points and unit tangents (complex), the
    points moved by `cross_track` of the root's offset from the path."""
    for b in range(tau.shape[0]):
        t = np.int64(tau[b])
        for k in range(N_LOOKUP):
            i = min(t + LOOKUP_INT[k], plan_last[b, 0]) + plan_base[b, 0]
            lookup_idx[b, k] = i
            plan_d[b, k] = plan_dist[i]
        gain = plan_gain[lookup_idx[b, 0]]
        lag = min(max(plan_d[b, 0] - progress[b], -lag_cm), lag_cm)
        lag_sum[b] = min(max(lag_sum[b] + lag_gain * lag, -lag_cm), lag_cm)
        lead = lag + lag_sum[b]
        for k in range(N_FUT):
            d = progress[b] + (plan_d[b, 1 + k] - plan_d[b, 0]) * gain + lead * catch_up[k]
            fut_d[b, k] = d
            gi = min(max(min(d, end_cm[b]) * inv_spacing[b, 0], 0.0), np.float64(last_idx[b, 0]))
            i0 = min(np.int64(gi), last_seg[b, 0])
            f = gi - i0
            j = i0 + path_base[b, 0]
            dv = path_seg[j, 2] + path_seg[j, 3] * f
            fut_xz[b, k] = path_seg[j, 0] + path_seg[j, 1] * f - cross_track * cross[b]
            fut_dir[b, k] = dv / abs(dv)


@njit(cache=True)
def assemble(
    x, head, cols, fut_xz, fut_dir, hist_xz, hist_dir, hist_gait, hist_h, root, yaw, lookup_idx, plan_gait, j_xz, j_y,
    v_xz, v_y, traj_xz, traj_dir, e_out,
):  # fmt: skip
    """Per row: the trajectory `traj_xz`, `traj_dir [B,12]` (past and now from the history ring columns
    `cols`, the future samples given), the heading `e_out = exp(i yaw)`, and the network's input `x` but
    its heights: the trajectory in the root's frame, the gaits, the joints relative to the previous frame's
    root."""
    prev = (head - 1) % HISTORY
    for b in range(x.shape[0]):
        e = complex(math.cos(yaw[b]), math.sin(yaw[b]))
        e_out[b] = e
        r = root[b]
        for s in range(N_SAMPLES):
            if s < N_PAST_NOW:
                p, d = hist_xz[b, cols[s]], hist_dir[b, cols[s]]
            else:
                p, d = fut_xz[b, s - N_PAST_NOW], fut_dir[b, s - N_PAST_NOW]
            traj_xz[b, s], traj_dir[b, s] = p, d
            lp, ld = (p - r) * e, d * e
            x[b, X_TRAJ_X + s], x[b, X_TRAJ_Z + s] = lp.real, lp.imag
            x[b, X_DIR_X + s], x[b, X_DIR_Z + s] = ld.real, ld.imag
            for g in range(N_GAITS):
                if s < N_PAST_NOW:
                    x[b, X_GAITS + g * N_SAMPLES + s] = hist_gait[b, cols[s], g]
                else:
                    x[b, X_GAITS + g * N_SAMPLES + s] = plan_gait[lookup_idx[b, 1 + s - N_PAST_NOW], g]
        pe = 1j / hist_dir[b, prev]  # exp(i*yaw_prev) = 1j / facing
        hx, hh = hist_xz[b, prev], hist_h[b, prev]
        for jt in range(N_JOINTS):
            jl, vl = (j_xz[b, jt] - hx) * pe, v_xz[b, jt] * pe
            x[b, X_JPOS + 3 * jt], x[b, X_JPOS + 3 * jt + 1], x[b, X_JPOS + 3 * jt + 2] = jl.real, j_y[b, jt] - hh, jl.imag
            x[b, X_JVEL + 3 * jt], x[b, X_JVEL + 3 * jt + 1], x[b, X_JVEL + 3 * jt + 2] = vl.real, v_y[b, jt], vl.imag


@njit(cache=True)
def pose(y, e, root, root_h, yaw, phase, progress, gait_now, j_xz, j_y, v_xz, v_y, blend, hist_h, head, rec):
    """Per row: joints from the network's output `y` in the current root frame, blended (`blend`: the
    previous pose's share) with the previous pose moved by its velocities (`j_*`, `v_*` in place); the
    frame's float64 record `rec` (`record.F64_COLUMNS`); the root height into the history ring."""
    for b in range(y.shape[0]):
        inv = 1.0 / e[b]
        r, rh = root[b], root_h[b]
        hist_h[b, head] = rh
        rec[b, R_ROOT], rec[b, R_ROOT + 1], rec[b, R_ROOT_H], rec[b, R_YAW] = r.real, r.imag, rh, yaw[b]
        rec[b, R_PHASE], rec[b, R_PROGRESS] = phase[b], progress[b]
        for g in range(N_GAITS):
            rec[b, R_GAIT + g] = gait_now[b, g]
        for jt in range(N_JOINTS):
            a, c = Y_JPOS + 3 * jt, Y_JVEL + 3 * jt
            w_xz = complex(np.float64(y[b, a]), np.float64(y[b, a + 2])) * inv + r
            w_y = np.float64(y[b, a + 1]) + rh
            vxz = complex(np.float64(y[b, c]), np.float64(y[b, c + 2])) * inv
            vy = np.float64(y[b, c + 1])
            jxz = (1.0 - blend) * (j_xz[b, jt] + vxz) + blend * w_xz
            jy = (1.0 - blend) * (j_y[b, jt] + vy) + blend * w_y
            j_xz[b, jt], j_y[b, jt], v_xz[b, jt], v_y[b, jt] = jxz, jy, vxz, vy
            rec[b, R_JXZ + 2 * jt], rec[b, R_JXZ + 2 * jt + 1], rec[b, R_JY + jt] = jxz.real, jxz.imag, jy


@njit(cache=True)
def advance(
    y, e, root, yaw, phase, tau, waited, progress, path_idx, cross, gait_q, gait_now, lookup_idx, plan_d,
    window, last_idx, path_base, path_xz, spacing, plan_stand, plan_phase_gain, plan_stand_in, plan_gait,
    plan_stop_cm, plan_stop_xz, plan_stop_dir, hist_xz, hist_dir, hist_gait, hist_d, head, consts,
):  # fmt: skip
    """Per row, after the record: the root moved by the network's velocity and turned (scaled by the stand
    factor), projected on the path within the search `window` and kept within `MAX_LATERAL_CM` of it, its
    advance past the stop in force limited, the phase, the plan clock (held for a lag or an arrival), the gait
    now, and the new frame `head` of the history rings. `consts`: MAX_LATERAL_CM, END_ZONE_CM, OVERSHOOT_CM,
    LAG_HOLD_CM, ARRIVE_HOLD_CM, ARRIVE_HOLD_FRAMES (controller.py)."""
    max_lateral, end_zone, overshoot, lag_hold, arrive_hold, arrive_frames = consts
    for b in range(y.shape[0]):
        stand = plan_stand[gait_q[b]]
        inv = 1.0 / e[b]
        old = root[b]
        new = old + complex(np.float64(y[b, Y_VX]), np.float64(y[b, Y_VZ])) * inv * stand
        yaw[b] = yaw[b] - stand * np.float64(y[b, Y_TURN])
        best_i, best_d2, best_off = np.int64(0), np.inf, 0j
        for k in range(window.shape[0]):
            i = min(max(path_idx[b] + window[k], 0), last_idx[b, 0])
            off = new - path_xz[i + path_base[b, 0]]
            d2 = off.real**2 + off.imag**2
            if k == 0 or d2 < best_d2:
                best_i, best_d2, best_off = i, d2, off
        path_idx[b] = best_i
        dist = abs(best_off)
        pull = max(dist - max_lateral, 0.0) / max(dist, 1e-9)
        r = new - best_off * pull
        cross[b] = best_off * (1.0 - pull)
        prog = best_i * spacing[b]
        q = lookup_idx[b, 0]
        if abs(prog - plan_stop_cm[q]) < end_zone:  # near the stop in force: no advance past it
            sxz, sdir = plan_stop_xz[q], plan_stop_dir[q]
            past = ((r - sxz) * sdir.conjugate()).real  # along the stop's tangent
            if past > 0.0:
                was = max(((old - sxz) * sdir.conjugate()).real, 0.0)
                ahead = max(past - was, 0.0)  # this frame's advance past the stop: shrinks to 0 at the limit
                limited = max(was + ahead * max(1.0 - was / overshoot, 0.0), min(past, was))
                r = r - (past - limited) * sdir
        root[b], progress[b] = r, prog
        phase[b] = (phase[b] + plan_phase_gain[gait_q[b]] * np.float64(y[b, Y_DPHASE])) % TWO_PI
        hold = (plan_d[b, N_LOOKUP - 1] - prog) > lag_hold
        if plan_stand_in[q] and not hold and plan_d[b, 0] - prog > arrive_hold and waited[b] < arrive_frames:
            waited[b] += 1  # a stand comes in short of the stop: the clock waits
            hold = True
        if not hold:
            tau[b] += 1.0
        gq = q if hold else lookup_idx[b, N_LOOKUP - 1]
        gait_q[b] = gq
        hist_xz[b, head], hist_d[b, head] = r, prog
        hist_dir[b, head] = complex(math.sin(yaw[b]), math.cos(yaw[b]))
        for g in range(N_GAITS):
            gait_now[b, g] = plan_gait[gq, g]
            hist_gait[b, head, g] = plan_gait[gq, g]
