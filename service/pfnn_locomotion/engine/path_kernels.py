"""The path maths of `geometry/path.py` compiled (numba): arc length, resampling at even arc length, the box
filter that eases corners, tangents, and `ease` in one call.

A character's path is a few hundred samples: numpy's per-call overhead made easing one path about 330 us (about
25 calls of a few us each), 40% of preparing a request. Every operation is numpy's, in numpy's order, no
fast-math, so the results are the same bits: `np.linalg.norm` of a 2-vector is `sqrt(x*x + z*z)`, `np.cumsum`
adds in order, `np.linspace(0, L, n + 1)` is `i * (L / n)` with the last exactly `L`, `np.interp` is its C
code's arithmetic (`slope * (x - xp[j]) + fp[j]`, a knot's own value at a knot), `np.gradient` is central
differences over 2 and one-sided at the ends (`tests/test_path_kernels.py` checks each against numpy).
"""

from __future__ import annotations

import math

import numpy as np

from .jit import njit


@njit(cache=True, nogil=True)
def polyline_length(pts):
    """Cumulative arc length `[N]` of a polyline `[N,2]` (`[0.0]` for no points)."""
    n = pts.shape[0]
    out = np.zeros(max(n, 1))
    acc = 0.0
    for i in range(1, n):
        dx, dz = pts[i, 0] - pts[i - 1, 0], pts[i, 1] - pts[i - 1, 1]
        acc += math.sqrt(dx * dx + dz * dz)
        out[i] = acc
    return out


@njit(cache=True, nogil=True)
def interp(x, xp, fp):
    """`np.interp(x, xp, fp)` for ascending `x` and strictly ascending `xp` (a walk instead of its binary search:
    the same interval, so the same bits)."""
    m = xp.shape[0]
    out = np.empty(x.shape[0])
    j = 0
    for i in range(x.shape[0]):
        v = x[i]
        if math.isnan(v):
            out[i] = v
            continue
        while j + 1 < m and xp[j + 1] <= v:
            j += 1
        if v < xp[0]:
            out[i] = fp[0]
        elif v > xp[m - 1]:
            out[i] = fp[m - 1]
        elif j == m - 1 or xp[j] == v:
            out[i] = fp[j]
        else:
            slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
            r = slope * (v - xp[j]) + fp[j]
            if math.isnan(r):
                r = slope * (v - xp[j + 1]) + fp[j + 1]
                if math.isnan(r) and fp[j] == fp[j + 1]:
                    r = fp[j]
            out[i] = r
    return out


@njit(cache=True, nogil=True)
def resample(pts, spacing):
    """Points `[M,2]` at even arc length `spacing` (the last exactly at the end) and their distances `[M]`:
    coincident points (steps of at most 1e-9 cm) dropped first."""
    cum = polyline_length(pts)
    n = pts.shape[0]
    keep = np.zeros(n, np.bool_)
    keep[0] = True
    for i in range(1, n):
        keep[i] = cum[i] - cum[i - 1] > 1e-9
    kp, kc = pts[keep], cum[keep]
    total = kc[kc.shape[0] - 1]
    m = max(int(math.ceil(total / spacing)), 1)
    step = total / m  # (0 for a path of one point: every sample 0, as numpy's zero-step case)
    s = np.empty(m + 1)
    for i in range(m + 1):
        s[i] = i * step
    s[m] = total
    out = np.empty((m + 1, 2))
    out[:, 0] = interp(s, kc, np.ascontiguousarray(kp[:, 0]))
    out[:, 1] = interp(s, kc, np.ascontiguousarray(kp[:, 1]))
    return out, s


@njit(cache=True, nogil=True)
def box_filter(pts, half):
    """Moving average of `2*half+1` samples, the ends extended along their tangents (so ends stay put)."""
    n = pts.shape[0]
    if half < 1 or n < 3:
        return pts.copy()
    w = 2 * half + 1
    padded = np.empty((n + 2 * half, 2))
    for c in range(2):
        d0, d1 = pts[1, c] - pts[0, c], pts[n - 1, c] - pts[n - 2, c]
        for k in range(half):
            padded[k, c] = pts[0, c] - (half - k) * d0
            padded[n + half + k, c] = pts[n - 1, c] + (k + 1) * d1
        for i in range(n):
            padded[half + i, c] = pts[i, c]
    csum = np.zeros((n + 2 * half + 1, 2))
    for c in range(2):
        acc = 0.0
        for i in range(n + 2 * half):
            acc += padded[i, c]
            csum[i + 1, c] = acc
    out = np.empty((n, 2))
    for i in range(n):
        for c in range(2):
            out[i, c] = (csum[w + i, c] - csum[i, c]) / w
    return out


@njit(cache=True, nogil=True)
def tangents(pts):
    """Unit tangents `[M,2]` of points `[M >= 2, 2]`: `np.gradient` along the samples, normalised (norms below
    1e-12 taken as 1e-12)."""
    n = pts.shape[0]
    out = np.empty((n, 2))
    for i in range(n):
        if i == 0:
            tx, tz = pts[1, 0] - pts[0, 0], pts[1, 1] - pts[0, 1]
        elif i == n - 1:
            tx, tz = pts[i, 0] - pts[i - 1, 0], pts[i, 1] - pts[i - 1, 1]
        else:
            tx, tz = (pts[i + 1, 0] - pts[i - 1, 0]) / 2.0, (pts[i + 1, 1] - pts[i - 1, 1]) / 2.0
        norm = max(math.sqrt(tx * tx + tz * tz), 1e-12)
        out[i, 0], out[i, 1] = tx / norm, tz / norm
    return out


@njit(cache=True, nogil=True)
def ease(pts, spacing, half):
    """`geometry.path.ease`'s arrays: the path resampled at `spacing`, box-filtered twice (`half`), resampled again
    at even eased arc length: its points `[M,2]`, distances `[M]`, unit tangents `[M,2]` and each sample's
    distance along the drawn path `[M]`."""
    orig, s0 = resample(pts, spacing)
    filtered = box_filter(box_filter(orig, half), half)
    fs = polyline_length(filtered)
    run = -np.inf
    for i in range(fs.shape[0]):  # np.maximum.accumulate(fs + arange * 1e-9): strictly increasing
        run = max(run, fs[i] + i * 1e-9)
        fs[i] = run
    xz, s = resample(filtered, spacing)
    return xz, s, tangents(xz), interp(s, fs, s0)
