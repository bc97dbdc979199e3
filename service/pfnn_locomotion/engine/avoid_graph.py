"""Who can meet whom: the space-time interaction graph of a crowd's plans (issue 18).

Two characters can only come close if their planned tracks pass within the sum of their radii (plus the
planning margin and the sideways give) at plan times that differ by at most the slack: avoidance delays a
character by at most `max_yield_seconds` (and may plan it that much earlier to keep an arrival frame), and
the arrival refinement moves a plan by a few frames, so two characters whose tracks are farther apart than
that in space-time can never meet, whatever avoidance does to either. The test is a function of the two
characters alone, so the connected parts of the graph are the same in a request and in any shard that holds
whole parts: the engine resolves avoidance per part, and the crowd client (`client/crowd.py`) and the crowd
Job shard by parts. All lengths here are world cm (the tracks are at the characters' own scale).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..client.contract import INTERNAL_FPS
from . import avoid_kernels
from .specs import AvoidanceSpec

# Frames between the samples of a track for the graph (the yields are checked every frame): fine enough that
# the padding (half the distance a character covers in that time, added per character) stays a few cm.
SAMPLE_FRAMES = 8
# Plan frames the arrival refinement may move a character after avoidance (it corrects a frame or two of
# miss, docs/engine.md "Arrival frames"); added to the slack. Chosen with a wide margin.
REFINE_SLACK_FRAMES = 30
# World cm added to the sum of radii when planning yields: the network follows its plan within a few cm (hip
# sway about 2 cm, the root kept within 10 cm of the path, a lag of a frame or two), so a plan that keeps this
# much more apart keeps the real roots apart. Chosen, then checked on the quality scenes (min separation).
MARGIN_CM = 15.0


@dataclasses.dataclass(frozen=True)
class Track:
    """A character's planned root on the ground: `xz [T,2]` world cm per plan frame (60 fps), standing at its
    start before frame 0 and at its end after the last; `radius` world cm; `reach` world cm it may be moved
    sideways (the corridor)."""

    xz: np.ndarray
    radius: float
    reach: float = 0.0
    followed: bool = False  # `xz` is where a root really went (animated): not lagged again (`avoid_fixed`)

    @functools.cached_property
    def as_followed(self) -> np.ndarray:
        """`xz` as the network follows it after its stops (`avoid_fixed.lagged`; `xz` itself when it has none or
        is `followed`), worked out once per track: every neighbour planned after it compares this."""
        from .avoid_fixed import lagged  # avoid_fixed builds on this module

        lg = None if self.followed else lagged(self.xz)
        return self.xz if lg is None else lg[0]

    def at(self, frames: int) -> np.ndarray:
        """`[frames, 2]`: the track padded with its last point (a finished character stands at its end)."""
        n = len(self.xz)
        if frames <= n:
            return self.xz[:frames]
        return np.vstack([self.xz, np.repeat(self.xz[-1:], frames - n, 0)])


def plan_xz(path_xz: np.ndarray, path_s: np.ndarray, distance_cm: np.ndarray, scale: float) -> np.ndarray:
    """World positions `[T,2]` of a plan: the eased path `path_xz [M,2]` at arc lengths `path_s [M]` read at
    the planned distances `distance_cm [T]` (all network cm), times `scale`."""
    x = np.interp(distance_cm, path_s, path_xz[:, 0])
    z = np.interp(distance_cm, path_s, path_xz[:, 1])
    return np.stack([x, z], -1) * scale


def slack_frames(avoid: AvoidanceSpec) -> int:
    """Plan frames by which two characters' times at a meeting may differ once avoidance has run: each may be
    delayed, or planned earlier, by up to `max_yield_seconds`, and refined by a few frames."""
    return int(2 * round(avoid.max_yield_seconds * INTERNAL_FPS) + 2 * REFINE_SLACK_FRAMES)


def _samples(tracks: list[Track]):
    """Every track sampled every SAMPLE_FRAMES: character index, time interval it stands for, position, pad
    (compiled, `avoid_kernels.track_samples`)."""
    lengths = [len(tr.xz) for tr in tracks]
    starts = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    size = sum(n // SAMPLE_FRAMES + 2 for n in lengths)
    who, lo, hi, pad = np.empty(size, np.int64), np.empty(size), np.empty(size), np.empty(size)
    pts = np.empty((size, 2))
    xz = np.concatenate([np.asarray(tr.xz, np.float64) for tr in tracks])
    reach = np.array([tr.reach for tr in tracks], np.float64)
    r = avoid_kernels.track_samples(xz, starts, reach, SAMPLE_FRAMES, who, lo, hi, pts, pad)
    return who[:r], lo[:r], hi[:r], pts[:r], pad[:r]


def interaction_pairs(tracks: list[Track], slack: int) -> np.ndarray:
    """Pairs `[E,2]` (i < j) of characters that can meet: tracks within `radius_i + radius_j + MARGIN_CM`
    (+ padding and reach) at plan times at most `slack` frames apart. A spatial hash of the samples, joined
    over neighbouring cells; the decision for a pair depends on those two tracks only."""
    if len(tracks) < 2:
        return np.zeros((0, 2), np.int64)
    who, lo, hi, pts, pad = _samples(tracks)
    radius = np.array([t.radius for t in tracks])[who]
    cell = float(2 * radius.max() + MARGIN_CM + 2 * pad.max()) + 1e-6  # at least every threshold
    ij = np.floor(pts / cell).astype(np.int64)
    key = ij[:, 0] * (1 << 32) + ij[:, 1]
    order = np.argsort(key, kind="stable")
    found = avoid_kernels.close_pairs(
        key, order, key[order], who, lo, hi, pts, radius, pad, float(slack), MARGIN_CM, len(tracks)
    )  # compiled: the same comparisons as numpy's, sample by sample
    keys = np.unique(found)
    return np.stack([keys // len(tracks), keys % len(tracks)], -1).astype(np.int64)


def components(n: int, pairs: np.ndarray) -> list[list[int]]:
    """The connected parts of the graph on `n` characters with edges `pairs [E,2]`, each in index order,
    ordered by their first index."""
    if n == 0:
        return []
    m = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)) if len(pairs) else None
    if m is None:
        return [[i] for i in range(n)]
    _, label = connected_components(m, directed=False)
    parts: dict[int, list[int]] = {}
    for i, lab in enumerate(label):
        parts.setdefault(int(lab), []).append(i)
    return sorted(parts.values(), key=lambda p: p[0])
