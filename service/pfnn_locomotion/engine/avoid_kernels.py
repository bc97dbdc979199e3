"""Avoidance's hottest comparison compiled (numba, through `jit.py`): the first frame a yielder's track comes
within a threshold of a fixed row (`avoid_fixed.Fixed._first`), scanned frame by frame so that it stops at the
first hit instead of comparing every row at every frame first. The same arithmetic as the numpy form it
replaces (squared distances as `dx * dx + dz * dz`, the same margins), so plans are the same bit for bit."""

from __future__ import annotations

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
