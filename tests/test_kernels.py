"""The frame loop's compiled kernels (engine/kernels.py): a row's numbers never depend on the other rows of the
batch, and the kernels read the controller's constants as they are when it steps. A stand-in network (a fixed
random layer, row by row, so its own rows are independent) drives the controller without onnxruntime; the
real network's batching is tests/test_batching.py's."""

from __future__ import annotations

import numpy as np

from pfnn_locomotion.engine import controller as C
from pfnn_locomotion.engine import gaits, kernels, layout, record
from pfnn_locomotion.engine.geometry import path as path_mod
from pfnn_locomotion.engine.geometry.terrain import FlatTerrain
from pfnn_locomotion.engine.units import ScaledGridTerrain


class RowNetwork:
    """y = a fixed random layer of x, one row at a time; root velocity forward, phase advancing."""

    rows_independent = True

    def __init__(self):
        rng = np.random.default_rng(7)
        self.w = (rng.standard_normal((layout.Y_DIM, layout.X_DIM)) * 0.01).astype(np.float32)

    def evaluate(self, x, phase, mode):
        y = np.stack([np.tanh(self.w @ row) for row in x]).astype(np.float32)
        y[:, layout.Y_ROOT_VEL_X] *= 0.1
        y[:, layout.Y_ROOT_VEL_Z] = 1.5 + y[:, layout.Y_ROOT_VEL_Z]
        y[:, layout.Y_TURN] *= 0.01
        y[:, layout.Y_DPHASE] = 0.02
        return y


def controller(speeds, corners):
    """One row per (speed cm/frame, path corner x cm): an eased two-segment path each, walking."""
    paths = [path_mod.ease(np.array([[0.0, 0.0], [0.0, 300.0], [cx, 600.0]]), 40.0) for cx in corners]
    B, M, T = len(paths), max(len(p.s) for p in paths), 700
    pxz, pdir = np.zeros((B, M), complex), np.zeros((B, M), complex)
    for i, p in enumerate(paths):
        n = len(p.s)
        pxz[i, :n], pdir[i, :n] = p.xz @ np.array([1.0, 1j]), p.tangent @ np.array([1.0, 1j])
        pxz[i, n:], pdir[i, n:] = pxz[i, n - 1], pdir[i, n - 1]
    t = np.arange(T, dtype=np.float64)
    batch = C.Batch(
        path_xz=pxz,
        path_dir=pdir,
        path_spacing=np.array([p.spacing for p in paths]),
        path_n=np.array([len(p.s) for p in paths]),
        plan_dist=np.stack([np.minimum(v * t, p.length) for v, p in zip(speeds, paths)]),
        plan_gait=np.repeat(np.repeat(gaits.WEIGHTS["walk"][None, None], T, 1), B, 0),
        plan_gain=np.ones((B, T)),
        plan_len=np.full(B, T),
        terrain=ScaledGridTerrain(FlatTerrain(0), np.ones(B)),
    )
    pose = np.zeros((B, layout.N_JOINTS, 3))
    pose[..., 1] = 90.0
    return C.Controller(
        RowNetwork(), "constant", batch, np.zeros((B, 2)), np.zeros(B), pose, np.zeros((B, layout.N_JOINTS, 3))
    )


def run(c, frames):
    return [c.step() for _ in range(frames)]


def test_rows_batched_equal_rows_alone():
    speeds, corners = [1.2, 1.6, 2.0, 1.4, 1.8], [0.0, 200.0, -150.0, 80.0, 300.0]
    together = run(controller(speeds, corners), 300)
    moved = np.abs(record.unpack(*together[-1])["root"] - record.unpack(*together[0])["root"])
    assert (moved > 50.0).all()  # every row walked along its path
    for i in range(len(speeds)):
        alone = run(controller(speeds[i : i + 1], corners[i : i + 1]), 300)
        for (f64, f32), (a64, a32) in zip(together, alone):
            assert f64[i].tobytes() == a64[0].tobytes() and f32[i].tobytes() == a32[0].tobytes()


def test_constants_are_read_when_stepping(monkeypatch):
    assert C.kernel_consts()[kernels.K_LAG_CM] == C.LAG_HOLD_CM
    monkeypatch.setattr(C, "LAG_HOLD_CM", 1e9)
    monkeypatch.setattr(C, "CATCH_UP", np.zeros(5))
    k = C.kernel_consts()
    assert k[kernels.K_LAG_CM] == 1e9 and not k[kernels.K_CATCH_UP :].any()


def test_the_kernel_cache_is_keyed_by_every_kernel_source(monkeypatch):
    """numba caches a function by its own file alone; `jit.py` keys the cache directory by all the kernel files,
    so an edit to a shared helper (`quat_scalar.py`) recompiles the kernels that inlined it."""
    from pathlib import Path

    from pfnn_locomotion.engine import jit

    key = jit.sources_key()
    assert key == jit.sources_key()
    read = Path.read_bytes

    def edited(self):
        data = read(self)
        return data + b"\n# edited\n" if self.name == "quat_scalar.py" else data

    monkeypatch.setattr(Path, "read_bytes", edited)
    assert jit.sources_key() != key
