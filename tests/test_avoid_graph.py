"""The interaction graph's join (`avoid_graph.interaction_pairs`, compiled in `avoid_kernels.close_pairs`) finds
exactly the pairs a comparison of every sample with every other finds: the spatial hash's cells are at least
every threshold wide, so no close pair is in cells further apart than neighbours."""

from __future__ import annotations

import numpy as np
import pytest

from pfnn_locomotion.engine.avoid_graph import MARGIN_CM, SAMPLE_FRAMES, Track, _samples, interaction_pairs


def np_samples(tracks: list[Track]):
    """The numpy code `avoid_kernels.track_samples` replaced."""
    who, lo, hi, pts, pad = [], [], [], [], []
    for i, tr in enumerate(tracks):
        n = len(tr.xz)
        t = np.arange(0, n, SAMPLE_FRAMES)
        if t[-1] != n - 1:
            t = np.r_[t, n - 1]
        step = np.linalg.norm(np.diff(tr.xz, axis=0), axis=-1).max() if n > 1 else 0.0
        who.append(np.full(len(t), i))
        lo.append(np.r_[-np.inf, 0.5 * (t[1:] + t[:-1])])
        hi.append(np.r_[0.5 * (t[1:] + t[:-1]), np.inf])
        pts.append(tr.xz[t])
        pad.append(np.full(len(t), 0.5 * SAMPLE_FRAMES * step + tr.reach))
    return (np.concatenate(who), np.concatenate(lo), np.concatenate(hi), np.vstack(pts), np.concatenate(pad))


def brute_pairs(tracks: list[Track], slack: int) -> set[tuple[int, int]]:
    who, lo, hi, pts, pad = _samples(tracks)
    radius = np.array([t.radius for t in tracks])[who]
    a, b = np.triu_indices(len(who), 1)
    keep = who[a] != who[b]
    keep &= (lo[a] - slack <= hi[b]) & (lo[b] - slack <= hi[a])
    thr = radius[a] + radius[b] + MARGIN_CM + pad[a] + pad[b]
    d = pts[a] - pts[b]
    keep &= d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] < thr * thr
    return {(int(min(i, j)), int(max(i, j))) for i, j in zip(who[a[keep]], who[b[keep]])}


def _crowd(rng, n: int) -> list[Track]:
    tracks = []
    for k in range(n):
        frames = (1, SAMPLE_FRAMES, SAMPLE_FRAMES + 1, 2 * SAMPLE_FRAMES)[k] if k < 4 else int(rng.integers(1, 300))
        start = rng.random(2) * 1500.0 - 750.0
        heading = rng.standard_normal(2)
        steps = np.cumsum(np.outer(np.ones(frames), heading / np.linalg.norm(heading) * rng.random() * 3.0), 0)
        xz = start + steps + rng.standard_normal((frames, 2)) * 0.3
        tracks.append(Track(xz, float(20.0 + 30.0 * rng.random()), float(rng.choice([0.0, 40.0]))))
    return tracks


@pytest.mark.parametrize("seed", range(6))
def test_samples_give_numpys_bits(seed):
    rng = np.random.default_rng(50 + seed)
    tracks = _crowd(rng, int(rng.integers(4, 30)))
    for a, b in zip(_samples(tracks), np_samples(tracks)):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("seed", range(12))
def test_the_join_finds_every_close_pair_and_no_other(seed):
    rng = np.random.default_rng(seed)
    tracks = _crowd(rng, int(rng.integers(2, 24)))
    slack = int(rng.choice([0, 60, 420]))
    got = {tuple(p) for p in interaction_pairs(tracks, slack).tolist()}
    assert got == brute_pairs(tracks, slack)
    assert got or seed % 3  # most crowds here meet somewhere (a test that finds nothing proves little)
