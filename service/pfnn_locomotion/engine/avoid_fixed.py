"""The fixed tracks one yielder keeps clear of (engine/avoid.py), and the network's lag after a stop.

A character that stops on its path and sets off again does not follow its plan's start: the network's
root falls behind the planned distance over the first second after setting off and stays behind (measured
on plaza_64, foot IK on: 5-47 cm along the path, a time lag of up to 27 frames at a walk; none after the
wait at a path's start, which is the plan's own first stand made longer). The frame loop's lag make-up
(clamped to 25 cm) does not recover it, so avoidance compares a track with a stop inside it where the
network will be rather than where it is planned: *lagged* (`lagged`), a time shift of its rest growing from 0
when it sets off to LAG_FRAMES over LAG_RAMP_FRAMES (the lag's middle: planning against both the plan and the
largest lag left more pairs unresolved on plaza_64, 29-36 against 17).
"""

from __future__ import annotations

import numpy as np

from . import avoid_kernels
from .avoid_graph import MARGIN_CM, Track

PATH_STRIDE = 4  # path samples (2 cm apart) per cell of the near-stretch table (`Fixed.bind`)
BIND_CHUNK = 32  # cells compared at a time against the other's points in their box (`Fixed.bind`)
CHECK_STEP = 2  # frames between the positions compared when looking for a shift (2 cm apart at a walk)
SHIFT_STEP = 4  # frames between the time shifts tried
# World cm added to the radii where the yielder stands still (waiting, or at its ends): a standing root stays
# put, so only the passer's wander from its plan needs room. Moving, MARGIN_CM (avoid_graph.py).
STAND_MARGIN_CM = 6.0
BOTH_STILL_MARGIN_CM = 1.0  # where both stand still (at their ends, say): neither wanders
STILL_CM2 = 0.05**2  # a track moving less than this (squared cm per frame) stands still
# The network's lag behind its plan after a stop inside the path (plan frames; measured, see the module
# docstring: 5-47 cm at 1.76 cm/frame, this is about the middle), reached LAG_RAMP_FRAMES after it sets off.
LAG_FRAMES = 16
LAG_RAMP_FRAMES = 60
MIN_STOP_FRAMES = 4  # a still stretch this long inside a track is a stop


def sq(v: np.ndarray) -> np.ndarray:
    """Squared lengths of the vectors along the last axis."""
    return np.einsum("...i,...i->...", v, v)


def lagged(xz: np.ndarray, lag: int = LAG_FRAMES) -> tuple[np.ndarray, np.ndarray] | None:
    """Track `xz [T,2]` as the network follows it after its stops (those between its first and last move):
    `(xz' [T + lag, 2], src [T + lag])`, the lagged positions and the plan frame each is read at; None when
    the track has no stop inside it."""
    if lag <= 0 or len(xz) < 3:
        return None
    moving = sq(np.diff(xz, axis=0)) >= STILL_CM2
    idx = np.flatnonzero(moving)
    if not len(idx):
        return None
    first, last = int(idx[0]), int(idx[-1])
    e = np.flatnonzero(np.diff(np.r_[0, (~moving[first:last]).astype(np.int8), 0]))
    starts, ends = e[::2] + first, e[1::2] + first  # still runs: [start, end) steps, moving again at `end`
    resume = ends[ends - starts >= MIN_STOP_FRAMES]
    if not len(resume):
        return None
    t = np.arange(len(xz) + lag, dtype=np.float64)
    delta = np.zeros_like(t)
    for r in resume:
        delta = np.maximum(delta, lag * np.clip((t - r) / LAG_RAMP_FRAMES, 0.0, 1.0))
    src = np.clip(t - delta, 0.0, len(xz) - 1)
    frames = np.arange(len(xz), dtype=np.float64)
    return np.stack([np.interp(src, frames, xz[:, 0]), np.interp(src, frames, xz[:, 1])], -1), src


class Fixed:
    """The fixed tracks one character keeps clear of, padded to a common horizon, as compared rows: each
    track as planned or, when it stops inside its path, lagged (`lagged`). `xz [R,H,2]`, thresholds `thr [R]`
    (sum of radii + `margin`), `row_ids [R]` the character of each row; `ids` the characters (each once) and
    `tracks` their planned tracks."""

    def __init__(self, others, radius: float, horizon: int, margin: float = MARGIN_CM):
        rows = [(j, tr.as_followed, tr.radius) for j, tr in others]
        self.ids = [j for j, _ in others]
        self.row_ids = [j for j, _, _ in rows]
        self.tracks = dict(others)
        self.h = max(horizon, max(len(x) for _, x, _ in rows)) + 1
        self.xz = np.stack([Track(x, 0.0).at(self.h) for _, x, _ in rows])
        self.thr = np.array([radius + r + margin for _, _, r in rows])
        self.lo, self.hi = self.xz.min(1), self.xz.max(1)  # [R,2] bounding boxes
        self.still = np.concatenate([sq(np.diff(self.xz, axis=1)) < STILL_CM2, np.ones((len(rows), 1), bool)], 1)

    def still_at(self, rows, n: int) -> np.ndarray:
        """`[len(rows), n]`: where those rows stand still (after the horizon they stand at their ends)."""
        s = self.still[rows]
        return s[:, :n] if n <= self.h else np.concatenate([s, np.ones((len(rows), n - self.h), bool)], 1)

    def bind(self, path, scale: float) -> None:
        """Which stretches of the yielder's (eased, network cm) path come near each row at all:
        `near [R, M / PATH_STRIDE]`, path samples every PATH_STRIDE within threshold + their spacing."""
        self.path_s = path.s
        pts = path.xz[::PATH_STRIDE] * scale
        pad = float(np.max(np.linalg.norm(np.diff(pts, axis=0), axis=-1))) if len(pts) > 1 else 0.0
        self.near = np.zeros((len(self.row_ids), len(pts)), bool)
        for n in range(len(self.row_ids)):
            lim = self.thr[n] + pad + 8.0  # + the track's own sampling (every 4 frames)
            box = ((pts >= self.lo[n] - lim) & (pts <= self.hi[n] + lim)).all(1)
            idx = np.flatnonzero(box)
            theirs = self.xz[n, ::4]
            for chunk in np.array_split(idx, -(-len(idx) // BIND_CHUNK)) if len(idx) else ():
                mine = pts[chunk]  # consecutive path samples: a small box, and only their points in it
                lo, hi = mine.min(0) - lim, mine.max(0) + lim
                close = theirs[((theirs >= lo) & (theirs <= hi)).all(1)]
                if len(close):
                    self.near[n, chunk] = sq(mine[:, None] - close[None]).min(1) < lim * lim

    def first_conflict(self, xz: np.ndarray, skip: set[int], margin_cut: float = 0.0):
        """The earliest `(frame, j)` at which track `xz [T,2]` (standing at its end after), lagged after its
        stops if it has any, comes within a threshold (less `margin_cut`) of a row, or None; the frame is
        the plan frame of the point where that happens. Those in `skip` are ignored."""
        lg = lagged(xz)
        if lg is None:
            return self._first(xz, skip, margin_cut)
        c = self._first(lg[0], skip, margin_cut)
        return None if c is None else (int(lg[1][min(c[0], len(lg[1]) - 1)]), c[1])

    def met(self, xz: np.ndarray) -> list[int]:
        """The characters (`ids` order) whose rows track `xz` comes within a threshold of at some frame, as
        `first_conflict` sees it (lagged after its stops: the lag worked out once for them all)."""
        lg = lagged(xz)
        seen = xz if lg is None else lg[0]
        if self._first(seen, set(), 0.0) is None:
            return []
        ids = set(self.ids)
        return [j for j in self.ids if self._first(seen, ids - {j}, 0.0) is not None]

    def _first(self, xz: np.ndarray, skip: set[int], margin_cut: float):
        """`first_conflict` of `xz` as given. Where it stands still the margin is STAND_MARGIN_CM."""
        live = [n for n, j in enumerate(self.row_ids) if j not in skip]
        if not live:
            return None
        t, k = avoid_kernels.first_hit(
            np.ascontiguousarray(xz, np.float64),
            self.xz,
            self.still,
            np.asarray(live, np.int64),
            self.thr,
            float(margin_cut),
            MARGIN_CM - BOTH_STILL_MARGIN_CM,
            MARGIN_CM - STAND_MARGIN_CM,
            STILL_CM2,
        )
        return None if t < 0 else (int(t), self.row_ids[live[k]])

    def needed_wait(self, xz, dist, t_w: int, limit: int, stand: bool = True, only=None, lag: int = 0):
        """Frames to hold track `xz [T,2]` at its frame-`t_w` point (a pure time shift of the rest, SHIFT_STEP
        steps) so that it keeps clear of every row (or of `only`'s) from then on, standing there meanwhile
        (`stand`; else the hold is spent moving slower before it); None if no wait up to `limit`. `lag`: the
        frames the network falls behind after the hold (a stop inside the path): the rest is checked shifted
        `lag` more. `dist [T]`: the track's plan distances. Checked every CHECK_STEP
        frames, where the path comes near the rows at all."""
        rest = xz[t_w:]
        end = self.h - 1  # compare up to the horizon (the finished stand at their ends)
        rows = [n for n, j in enumerate(self.row_ids) if only is None or j == only]
        if stand:
            still = self.thr[rows] - MARGIN_CM + STAND_MARGIN_CM
            at = np.array(rows, np.int64)
            reach = ((self.lo[at] - still[:, None] <= xz[t_w]) & (self.hi[at] + still[:, None] >= xz[t_w])).all(1)
            at, still = at[reach], still[reach]  # rows whose box (+ threshold) holds the wait point
            close = (sq(self.xz[at, t_w:] - xz[t_w]) < (still**2)[:, None]).any(0)
            clear_until = t_w + (int(np.argmax(close)) if close.any() else end)
        else:
            clear_until = end
        # The (row, rest frame) pairs that can meet at all: where the rest is on a stretch of the path near
        # that row (`bind`).
        u = np.r_[np.arange(0, len(rest), CHECK_STEP), len(rest) - 1]
        grid = np.minimum(np.searchsorted(self.path_s, dist[np.minimum(t_w + u, len(dist) - 1)]), len(self.path_s) - 1)
        near = self.near[rows][:, grid // PATH_STRIDE]  # [rows, u]
        r_idx, u_idx = np.nonzero(near)
        jj, uu = np.array(rows, np.int64)[r_idx], u[u_idx]
        thr2 = self.thr[jj] ** 2
        # Where in time each row is inside the box of the rest's points near it (+ its threshold): a pair can
        # only meet at such a time, so a chunk of shifts compares only the pairs with one in their window.
        inside = np.zeros((len(rows), self.h + 1), np.int32)
        for r in np.unique(r_idx).tolist():
            mine = rest[uu[r_idx == r]]
            t = float(self.thr[rows[r]])
            box = ((self.xz[rows[r]] >= mine.min(0) - t) & (self.xz[rows[r]] <= mine.max(0) + t)).all(1)
            inside[r, 1:] = np.cumsum(box)
        last = len(rest) - 1
        tail_rows = np.array(rows, np.int64)
        tail_thr = self.thr[tail_rows] - MARGIN_CM + STAND_MARGIN_CM  # it stands at its end
        reach = (self.lo[tail_rows] - tail_thr[:, None] <= rest[-1]) & (
            self.hi[tail_rows] + tail_thr[:, None] >= rest[-1]
        )
        tail_rows, tail_thr2 = (
            tail_rows[reach.all(1)],
            (tail_thr[reach.all(1)] ** 2)[:, None],
        )  # those that come near it
        run = -(-lag // SHIFT_STEP)  # the shift the rest really has is `run` steps more
        oks: list[bool] = []
        for w0 in range(0, limit + run * SHIFT_STEP + 1, SHIFT_STEP * 16):
            ws = np.arange(w0, min(limit + run * SHIFT_STEP, w0 + SHIFT_STEP * 15) + 1, SHIFT_STEP)
            ws = ws[t_w + ws + last < end] if len(ws) else ws
            if not len(ws):
                return None
            ok = np.ones(len(ws), bool)
            if stand:
                ok &= t_w + ws <= clear_until
            if len(jj) and ok.any():
                live = ws[ok]
                a, b = t_w + live[0] + uu, t_w + live[-1] + uu
                p = np.flatnonzero(inside[r_idx, b + 1] > inside[r_idx, a])  # pairs that can meet in the chunk
                if len(p):
                    at = t_w + live[:, None] + uu[p][None]
                    ok[ok] = (sq(self.xz[jj[p][None], at] - rest[uu[p]][None]) >= thr2[p][None]).all(1)
            for k in np.flatnonzero(ok).tolist():  # after its end it stands there
                tail = self.xz[tail_rows, t_w + ws[k] + last :: CHECK_STEP]
                ok[k] = bool((sq(tail - rest[-1]) >= tail_thr2).all())
            oks.extend(ok.tolist())
            for k in range(max(0, len(oks) - len(ok) - run), len(oks) - run):
                if k * SHIFT_STEP > limit:
                    return None
                if oks[k + run]:
                    return k * SHIFT_STEP
            if stand and t_w + ws[-1] > clear_until:
                return None
        return None
