"""The compiled path maths (`engine/path_kernels.py`) give numpy's bits: each function against the numpy code it
replaced, on random polylines (coincident points, tiny and long segments, straight and closed paths)."""

from __future__ import annotations

import numpy as np
import pytest

from pfnn_locomotion.engine import path_kernels as pk
from pfnn_locomotion.engine.geometry import path as path_mod


def np_length(pts):
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=-1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def np_resample(pts, spacing):
    cum = np_length(pts)
    keep = np.r_[True, np.diff(cum) > 1e-9]
    pts, cum = pts[keep], cum[keep]
    n = max(int(np.ceil(cum[-1] / spacing)), 1)
    s = np.linspace(0.0, cum[-1], n + 1)
    return np.stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])], -1), s


def np_box(pts, half):
    if half < 1 or len(pts) < 3:
        return pts
    d0, d1 = pts[1] - pts[0], pts[-1] - pts[-2]
    k = np.arange(half, 0, -1)[:, None]
    padded = np.concatenate([pts[0] - k * d0, pts, pts[-1] + k[::-1] * d1])
    c = np.cumsum(np.vstack([np.zeros((1, 2)), padded]), axis=0)
    w = 2 * half + 1
    return (c[w:] - c[:-w]) / w


def np_tangents(pts):
    tan = np.gradient(pts, axis=0)
    return tan / np.maximum(np.linalg.norm(tan, axis=-1, keepdims=True), 1e-12)


def np_ease(pts, radius):
    orig, s0 = np_resample(pts, path_mod.SPACING_CM)
    half = int(round(radius / path_mod.SPACING_CM / 2))
    filtered = np_box(np_box(orig, half), half)
    fs = np_length(filtered)
    fs = np.maximum.accumulate(fs + np.arange(len(fs)) * 1e-9)
    xz, s = np_resample(filtered, path_mod.SPACING_CM)
    return xz, s, np_tangents(xz), np.interp(s, fs, s0)


def polylines(seed: int, count: int):
    rng = np.random.default_rng(seed)
    for k in range(count):
        n = int(rng.integers(2, 40))
        kind = k % 4
        if kind == 0:  # a wandering path
            pts = np.cumsum(rng.normal(0, rng.uniform(1, 300), (n, 2)), 0)
        elif kind == 1:  # coincident and nearly coincident points
            pts = np.cumsum(rng.normal(0, 50, (n, 2)), 0)
            pts[rng.integers(0, n, n // 3)] = pts[0]
            pts = np.repeat(pts, rng.integers(1, 3, n), 0)
        elif kind == 2:  # straight, with a tiny step
            pts = np.stack([np.linspace(0, rng.uniform(1, 2000), n), np.zeros(n)], -1)
            pts[-1] += 1e-10
        else:  # a closed loop
            a = np.linspace(0, 2 * np.pi, n)
            pts = rng.uniform(50, 500) * np.stack([np.cos(a), np.sin(a)], -1)
        yield np.ascontiguousarray(pts + rng.uniform(-1e4, 1e4, 2))


def same(a, b) -> bool:
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def test_length_resample_box_and_tangents_are_numpys_bits():
    for pts in polylines(1, 120):
        assert same(pk.polyline_length(pts), np_length(pts))
        for spacing in (2.0, 0.5, 7.3):
            got, want = pk.resample(pts, spacing), np_resample(pts, spacing)
            assert same(got[0], want[0]) and same(got[1], want[1])
        xz, _ = np_resample(pts, 2.0)
        for half in (0, 1, 5, 30):
            assert same(pk.box_filter(xz, half), np_box(xz, half))
        assert same(pk.tangents(xz), np_tangents(xz))


@pytest.mark.parametrize("radius", [0.0, 8.0, 40.0, 150.0])
def test_ease_is_numpys_bits(radius):
    for pts in polylines(2, 60):
        got = path_mod.ease(pts, radius)
        want = np_ease(pts, radius)
        for g, w in zip((got.xz, got.s, got.tangent, got.original_at), want):
            assert same(g, w)


def test_interp_at_knots_outside_and_between():
    rng = np.random.default_rng(3)
    for _ in range(200):
        xp = np.cumsum(rng.uniform(1e-6, 10, int(rng.integers(1, 30))))
        fp = rng.normal(0, 100, len(xp))
        x = np.sort(np.concatenate([rng.uniform(xp[0] - 5, xp[-1] + 5, 40), xp, [xp[0], xp[-1]]]))
        assert same(pk.interp(x, xp, fp), np.interp(x, xp, fp))
