"""Avoidance's hottest comparisons compiled (numba, through `jit.py`): the first frame a yielder's track comes
within a threshold of a fixed row (`avoid_fixed.Fixed._first`), scanned frame by frame so that it stops at the
first hit instead of comparing every row at every frame first; and the interaction graph's join of track samples
in neighbouring cells (`avoid_graph.interaction_pairs`), sample by sample instead of numpy's blocks of repeated
indices (a 64-character request's graph took about 9 ms, 40% of preparing it). The same arithmetic as the numpy
forms they replace (squared distances as `dx * dx + dz * dz`, the same margins), so plans are the same bit for
bit."""

from __future__ import annotations

import math

import numpy as np

from .jit import njit


@njit(cache=True)
def first_hit(xz, rows_xz, rows_still, live, thr, margin_cut, both_cut, stand_cut, still_cm2):  # pragma: no cover
    """The first `(frame, k)` at which track `xz [M,2]` (standing at its end after) comes within
    `thr[live[k]] - margin_cut` (less `both_cut` where both stand still, `stand_cut` where only it does) of row
    `live[k]` of `rows_xz [R,H,2]` (standing at its end after, `rows_still [R,H]` where it stands still), or
    `(-1, -1)`: `Fixed._first`'s scan over `max(M, H)` frames."""
    m, h = xz.shape[0], rows_xz.shape[1]
    n = max(m, h)
    for t in range(n):
        i = min(t, m - 1)
        x, z = xz[i, 0], xz[i, 1]
        if t + 1 < m:
            ddx, ddz = xz[t + 1, 0] - x, xz[t + 1, 1] - z
            still = ddx * ddx + ddz * ddz < still_cm2
        else:
            still = True
        tt = min(t, h - 1)
        for k in range(live.shape[0]):
            r = live[k]
            dx, dz = rows_xz[r, tt, 0] - x, rows_xz[r, tt, 1] - z
            d2 = dx * dx + dz * dz
            cut = 0.0
            if still:
                cut = both_cut if (t >= h or rows_still[r, t]) else stand_cut
            lim = (thr[r] - margin_cut) - cut
            lim = max(lim, 0.0)
            if d2 < lim * lim:
                return t, k
    return -1, -1


@njit(cache=True, nogil=True)
def close_pairs(key, order, skey, who, lo, hi, pts, radius, pad, slack, margin, n_chars):
    """`avoid_graph.interaction_pairs`' join: for every sample `a` and the samples `b` of the cells in half its 3x3
    neighbourhood (`key` = cell x * 2^32 + cell z; `order` sorts `key` stably into `skey`), of another
    character (`who`), whose time intervals `[lo, hi]` overlap within `slack` frames and whose points `pts [S,2]`
    are closer than `radius[a] + radius[b] + margin + pad[a] + pad[b]` (squared, `dx * dx + dz * dz`): the pair's
    key `min(who) * n_chars + max(who)`, once or more each (the caller takes the unique ones)."""
    cap = 1024
    out = np.empty(cap, np.int64)
    n = 0
    s = key.shape[0]
    for a in range(s):
        for o in range(5):  # (0, 0), (1, -1), (1, 0), (1, 1), (0, 1)
            dx = 0 if o == 0 or o == 4 else 1
            dz = -1 if o == 1 else (1 if o == 3 or o == 4 else 0)
            nk = key[a] + dx * (1 << 32) + dz
            q = np.searchsorted(skey, nk)
            while q < s and skey[q] == nk:
                b = order[q]
                q += 1
                wa, wb = who[a], who[b]
                if wa == wb:
                    continue
                if not (lo[a] - slack <= hi[b] and lo[b] - slack <= hi[a]):
                    continue
                thr = radius[a] + radius[b] + margin + pad[a] + pad[b]
                ex, ez = pts[a, 0] - pts[b, 0], pts[a, 1] - pts[b, 1]
                if ex * ex + ez * ez < thr * thr:
                    if n == cap:
                        grown = np.empty(2 * cap, np.int64)
                        grown[:n] = out[:n]
                        out, cap = grown, 2 * cap
                    out[n] = min(wa, wb) * n_chars + max(wa, wb)
                    n += 1
    return out[:n]


@njit(cache=True, nogil=True)
def track_samples(xz, starts, reach, every, who, lo, hi, pts, pad):
    """`avoid_graph._samples` over every track at once: track `i` is `xz[starts[i]:starts[i+1]]` (at least one
    frame), sampled every `every` frames and at its last; each sample's character, the time interval it stands for
    (halfway to its neighbours, the first and last open-ended), its point, and its padding (half the distance
    covered in `every` frames at the track's largest step, plus `reach[i]`), written from row 0 in order."""
    r = 0
    half = 0.5 * every
    for i in range(starts.shape[0] - 1):
        a, n = starts[i], starts[i + 1] - starts[i]
        step = 0.0
        for f in range(1, n):
            dx, dz = xz[a + f, 0] - xz[a + f - 1, 0], xz[a + f, 1] - xz[a + f - 1, 1]
            d = math.sqrt(dx * dx + dz * dz)
            if f == 1 or d > step or d != d:
                step = d
        p = half * step + reach[i]
        k = (n + every - 1) // every
        last = (k - 1) * every != n - 1
        m = k + 1 if last else k
        for j in range(m):
            t = j * every if j < k else n - 1
            who[r + j] = i
            pts[r + j, 0], pts[r + j, 1] = xz[a + t, 0], xz[a + t, 1]
            pad[r + j] = p
            if j == 0:
                lo[r] = -np.inf
            else:
                prev = (j - 1) * every
                mid = 0.5 * (t + prev)
                lo[r + j] = mid
                hi[r + j - 1] = mid
        hi[r + m - 1] = np.inf
        r += m
    return r
