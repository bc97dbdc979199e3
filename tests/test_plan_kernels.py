"""The compiled plan maths (`engine/plan_kernels.py`) give numpy's bits: each kernel against the numpy code it
replaced, on random grids (stops at the ends, in the middle and doubled, overlapping segments, gaps, a single
sample), and whole plans against the golden scenes (`tests/test_golden.py`)."""

from __future__ import annotations

import numpy as np
import pytest

from pfnn_locomotion.engine import gaits
from pfnn_locomotion.engine import plan_kernels as pk
from pfnn_locomotion.engine.plan import GAIT_ROWS


def np_limit_acceleration(speed, ds, stop_idx, accel):
    target = speed.astype(np.float64) ** 2
    target[0] = target[-1] = 0.0
    target[np.minimum(np.asarray(stop_idx, np.int64), len(target) - 1)] = 0.0
    c = np.concatenate([[0.0], np.cumsum(2.0 * accel * ds)])
    u = np.minimum.accumulate(target - c) + c
    rc = c[-1] - c
    u = np.minimum(u, (np.minimum.accumulate((u - rc)[::-1]) + rc[::-1])[::-1])
    return np.sqrt(np.maximum(u, 0.0))


def np_grid(s, segs, stops, base, accel):
    """`segs`: (start, end, speed, gait, face) of the moving segments in order; `stops`: (index, frames)."""
    speed = np.full(len(s), gaits.NATURAL_SPEED["walk"])
    gait = np.full(len(s), 1)
    face = np.full(len(s), -1)
    for lo, hi, v, g, k in segs:
        m = (s >= lo) & (s < hi)
        speed[m], gait[m], face[m] = v, g, k
    ds = np.diff(s)
    v = np_limit_acceleration(speed, ds, [i for i, _ in stops], accel)
    dt = 2.0 * ds / np.maximum(v[1:] + v[:-1], 1e-6)
    t = base + np.concatenate([[0.0], np.cumsum(dt)])
    for i, frames in stops:
        t[i + 1 :] += frames
    return t, gait, face


def np_gait_weights(times, names, T, w):
    frame_t = np.arange(T, dtype=np.float64)
    which = np.clip(np.searchsorted(times, frame_t, side="right") - 1, 0, len(names) - 1)
    onehot = GAIT_ROWS[names[which]]
    pad = np.concatenate([np.repeat(onehot[:1], w, 0), onehot, np.repeat(onehot[-1:], w, 0)])
    cum = np.cumsum(np.vstack([np.zeros((1, GAIT_ROWS.shape[1])), pad]), 0)
    return ((cum[w:] - cum[:-w]) / w)[w // 2 : w // 2 + T]


def _grid_case(rng, m):
    spacing = 1.5 + rng.random()
    s = np.cumsum(np.r_[0.0, np.full(m - 1, spacing) * (1 + 0.01 * rng.standard_normal(m - 1))])
    n_seg = int(rng.integers(0, 4))
    segs = []
    for k in range(n_seg):
        lo, hi = np.sort(rng.random(2) * s[-1] * 1.1 - 0.05 * s[-1])
        g = int(rng.integers(1, 5))
        segs.append(
            (float(lo), float(hi), float(gaits.NATURAL_SPEED[gaits.NAMES[g]] * (0.7 + 0.6 * rng.random())), g, k)
        )
    stops = [(int(i), int(f)) for i, f in zip(rng.integers(0, m, rng.integers(0, 3)), rng.integers(0, 200, 3))]
    if m > 2 and rng.random() < 0.3:
        stops += [stops[0]] if stops else [(m - 1, 30)]  # a doubled stop, or one at the end
    return s, segs, stops


@pytest.mark.parametrize("seed", range(40))
def test_grid_and_limit_acceleration_give_numpys_bits(seed):
    rng = np.random.default_rng(seed)
    m = 1 if seed == 0 else int(rng.integers(2, 600))
    s, segs, stops = _grid_case(rng, m)
    base = int(rng.integers(0, 60))
    want = np_grid(s, segs, stops, base, gaits.ACCELERATION)
    got = pk.grid(
        s,
        np.array([g[0] for g in segs], np.float64),
        np.array([g[1] for g in segs], np.float64),
        np.array([g[2] for g in segs], np.float64),
        np.array([g[3] for g in segs], np.int64),
        np.array([g[4] for g in segs], np.int64),
        gaits.NATURAL_SPEED["walk"],
        np.array([i for i, _ in stops], np.int64),
        np.array([f for _, f in stops], np.float64),
        float(base),
        2.0 * gaits.ACCELERATION,
    )
    for a, b in zip(got, want):
        assert a.tobytes() == np.asarray(b, a.dtype).tobytes() and a.dtype == np.asarray(b).astype(a.dtype).dtype
    speed = 0.5 + 3 * rng.random(m)
    ds = np.diff(s)
    idx = [i for i, _ in stops]
    assert (
        pk.limit_acceleration(speed, ds, np.array(idx, np.int64), 2.0 * 0.04).tobytes()
        == np_limit_acceleration(speed, ds, idx, 0.04).tobytes()
    )


@pytest.mark.parametrize("seed", range(30))
def test_gait_weights_give_numpys_bits(seed):
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(1, 40))
    times = np.sort(rng.random(n) * 500.0)
    times[0] = 0.0
    names = rng.integers(0, len(gaits.NAMES), n).astype(np.int64)
    T = int(rng.integers(1, 700))
    w = int(rng.choice([1, 2, 7, gaits.TRANSITION_FRAMES]))
    out = np.empty((T, GAIT_ROWS.shape[1]))
    pk.gait_weights(np.searchsorted(times, np.arange(T, dtype=np.float64), side="right"), names, GAIT_ROWS, w, out)
    assert out.tobytes() == np_gait_weights(times, names, T, w).tobytes()
