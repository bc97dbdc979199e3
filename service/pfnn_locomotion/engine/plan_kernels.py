"""The plan's per-sample and per-frame maths of `plan.py` compiled (numba): the acceleration limit's two passes and
the gait weights per frame (the interval's gait, then the box of `TRANSITION_FRAMES`).

A plan is a few hundred samples and frames, built once per character and many times by avoidance's trial plans:
numpy's per-call overhead made these about 230 us of a plan's 470 (about twenty calls). Every operation is
numpy's, in numpy's order, no fast-math, so the results are the same bits: `x ** 2` is `x * x`,
`np.cumsum` and `np.minimum.accumulate` run in order, `np.minimum` / `np.maximum` keep a NaN
(`tests/test_plan_kernels.py` checks each against the numpy code it replaced).
"""

from __future__ import annotations

import math

import numpy as np

from .jit import njit


@njit(cache=True, nogil=True)
def _nmin(a, b):
    """`np.minimum` of two floats: a NaN wins, else the smaller (`b` on a tie)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a < b else b


@njit(cache=True, nogil=True)
def limit_acceleration(speed, ds, stop_idx, accel2):
    """Speeds `[M]` along the distance grid (`grid`'s) from target speeds `speed [M]` over grid steps `ds [M-1]`,
    0 at both ends and at each `stop_idx` (clipped to the grid), squared speed changing by at most `accel2 * ds`
    (`accel2` = 2 x the acceleration). Forward: a running minimum of `target - c` plus `c` (`c` the cumulative
    `accel2 * ds`); backward the same from the end; the square root of the smaller (at least 0)."""
    m = speed.shape[0]
    target = np.empty(m)
    for i in range(m):
        target[i] = speed[i] * speed[i]
    target[0] = 0.0
    target[m - 1] = 0.0
    for k in range(stop_idx.shape[0]):
        target[min(stop_idx[k], m - 1)] = 0.0
    c = np.empty(m)
    c[0] = 0.0
    acc = 0.0
    for i in range(m - 1):
        acc += accel2 * ds[i]
        c[i + 1] = acc
    u = np.empty(m)
    run = target[0] - c[0]
    u[0] = run + c[0]
    for i in range(1, m):
        run = _nmin(run, target[i] - c[i])
        u[i] = run + c[i]
    last = c[m - 1]
    out = np.empty(m)
    run = 0.0
    for k in range(m):  # k-th from the end: (u - rc)[::-1], its running minimum, + rc[::-1]
        i = m - 1 - k
        rc = last - c[i]
        d = u[i] - rc
        run = d if k == 0 else _nmin(run, d)
        w = _nmin(u[i], run + rc)
        if w != w:
            out[i] = w
        else:
            out[i] = math.sqrt(w if w > 0.0 else 0.0)
    return out


@njit(cache=True, nogil=True)
def gait_weights(pos, names, weights, w, out):
    """`build_plan`'s gait per frame into `out [T, G]`: frame `f` takes the row `weights[names[pos[f] - 1]]` (the
    gait of the key interval it falls in; `pos` = `np.searchsorted(times, frames, side="right")`, clipped to the
    keys), then the centred box of `w` frames over those rows padded with `w` copies of the first and of the last
    (`np.cumsum` down the padded rows from a zero row, `(c[w:] - c[:-w]) / w`, rows `w // 2 ..`)."""
    T, G = out.shape
    n = names.shape[0]
    P = T + 2 * w
    rows = np.empty(P, np.int64)  # the padded rows' gaits
    for f in range(T):
        k = min(max(pos[f] - 1, 0), n - 1)
        rows[w + f] = names[k]
    for f in range(w):
        rows[f] = rows[w]
        rows[w + T + f] = rows[w + T - 1]
    cum = np.empty((P + 1, G))
    for g in range(G):
        cum[0, g] = 0.0
    for i in range(P):
        r = rows[i]
        for g in range(G):
            cum[i + 1, g] = cum[i, g] + weights[r, g]
    h = w // 2
    for f in range(T):
        for g in range(G):
            out[f, g] = (cum[f + h + w, g] - cum[f + h, g]) / w


@njit(cache=True, nogil=True)
def grid(s, seg_lo, seg_hi, seg_speed, seg_gait, seg_face, walk_speed, stop_at, stop_frames, base, accel2):
    """`plan._timeline`'s numbers per distance-grid sample `s [M]`: each moving segment `k` (in order, a later one
    winning) sets the target speed `seg_speed[k]`, gait `seg_gait[k]` and facing segment `seg_face[k]` on the samples in
    `[seg_lo[k], seg_hi[k])` (elsewhere walk, `walk_speed`, facing -1); the acceleration limit
    (`limit_acceleration`, 0 at each `stop_at`); the time each sample is passed: `base` plus the running sum of
    `2 ds / max(v_i + v_i+1, 1e-6)`, every time after a stop pushed back by its `stop_frames` (in the stops'
    order). Returns `(t [M], gait [M] int, face [M] int)`."""
    m = s.shape[0]
    speed = np.full(m, walk_speed)
    gait = np.full(m, 1, np.int64)
    face = np.full(m, -1, np.int64)
    for k in range(seg_lo.shape[0]):
        lo, hi = seg_lo[k], seg_hi[k]
        for i in range(m):
            if s[i] >= lo and s[i] < hi:
                speed[i] = seg_speed[k]
                gait[i] = seg_gait[k]
                face[i] = seg_face[k]
    ds = np.empty(max(m - 1, 0))
    for i in range(m - 1):
        ds[i] = s[i + 1] - s[i]
    v = limit_acceleration(speed, ds, stop_at, accel2)
    t = np.empty(m)
    t[0] = base + 0.0
    acc = 0.0
    for i in range(m - 1):
        q = v[i + 1] + v[i]
        acc += 2.0 * ds[i] / (q if q > 1e-6 or q != q else 1e-6)
        t[i + 1] = base + acc
    for k in range(stop_at.shape[0]):
        for i in range(stop_at[k] + 1, m):
            t[i] += stop_frames[k]
    return t, gait, face
