"""The PFNN forward pass on onnxruntime (CPU), in three phase modes, for a batch of characters.

`Network.evaluate(x[B,342], phase_rad[B], mode) -> y[B,311]`. Constant and linear mode group the batch by
phase bin (one call per distinct bin); cubic mode is one call whatever the phases. `evaluate_reference` is
the float64 numpy definition every mode is tested against.
"""

from __future__ import annotations

import os
import threading

import numpy as np

from . import layout, onnx_export
from . import weights as weights_mod

MODES = ("constant", "linear", "cubic")
TWO_PI = 2.0 * np.pi
_POOL_LOCK = threading.Lock()
_POOL_SET = False


def phase_bin(phase_rad: np.ndarray, n_bins: int) -> np.ndarray:
    """Index of the bin a phase falls in, `floor(n * p / 2pi) mod n` (the reference's constant mode)."""
    p = np.mod(np.asarray(phase_rad, np.float64), TWO_PI)
    return np.floor(p / TWO_PI * n_bins).astype(np.int64) % n_bins


def linear_mix(phase_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pair index into the 10-bin set and the mix `[B,2] = (1-m, m)` toward the next bin."""
    p = np.mod(np.asarray(phase_rad, np.float64), TWO_PI) / TWO_PI * len(onnx_export.LINEAR_BINS)
    idx = np.floor(p).astype(np.int64) % len(onnx_export.LINEAR_BINS)
    m = p - np.floor(p)
    return idx, np.stack([1.0 - m, m], axis=-1)


def _elu(v):
    return np.where(v > 0, v, np.expm1(np.minimum(v, 0)))


def evaluate_reference(
    w: weights_mod.PFNNWeights,
    x: np.ndarray,
    phase_rad: np.ndarray,
    mode: str,
    control_points: weights_mod.ControlPoints | None = None,
) -> np.ndarray:
    """float64 numpy forward pass of one mode (no folding, the formula of the paper): `x [B,342]`,
    `phase_rad [B]` -> `y [B,311]`."""
    x = np.asarray(x, np.float64)
    phase_rad = np.asarray(phase_rad, np.float64)
    layers64 = [(W.astype(np.float64), b.astype(np.float64)) for W, b in w.layers()]
    if mode == "constant":
        bin_idx = phase_bin(phase_rad, weights_mod.N_BINS)
        per_row = [[(W[bin_idx[r]], b[bin_idx[r]]) for W, b in layers64] for r in range(len(x))]
    elif mode == "linear":
        idx, mix = linear_mix(phase_rad)
        bins = onnx_export.LINEAR_BINS
        per_row = []
        for r in range(len(x)):
            a, c = bins[idx[r]], bins[(idx[r] + 1) % len(bins)]
            per_row.append(
                [(mix[r, 0] * W[a] + mix[r, 1] * W[c], mix[r, 0] * b[a] + mix[r, 1] * b[c]) for W, b in layers64]
            )
    elif mode == "cubic":
        cp = control_points or weights_mod.recover_control_points(w)
        coef = weights_mod.catmull_rom_coefficients(phase_rad)
        per_row = [[(np.tensordot(coef[r], W, 1), coef[r] @ b) for W, b in cp.layers] for r in range(len(x))]
    else:
        raise ValueError(f"mode: unknown {mode!r}; use one of {MODES}")
    out = np.empty((len(x), layout.Y_DIM))
    xn = (x - w.Xmean) / w.Xstd
    for r, layers in enumerate(per_row):
        h = xn[r]
        for li, (W, b) in enumerate(layers):
            h = W @ h + b
            if li < 2:
                h = _elu(h)
        out[r] = h * w.Ystd + w.Ymean
    return out


def _set_global_pool(threads: int) -> None:
    """All sessions share one process-wide intra-op pool (per-session spinning pools cost 20-50x here)."""
    global _POOL_SET
    with _POOL_LOCK:
        if not _POOL_SET:
            import onnxruntime as ort

            ort.set_global_thread_pool_sizes(threads, 1)
            _POOL_SET = True


def default_threads() -> int:
    """Intra-op threads of the shared pool: `PFNN_THREADS`, else up to 2. On a quiet 2-core machine two
    threads halve batch-1 latency (constant mode 93 vs 163 us, phase advancing); on a machine shared with
    other busy processes one thread is faster (a spinning worker competes with them): set PFNN_THREADS=1."""
    return int(os.environ.get("PFNN_THREADS") or min(2, os.cpu_count() or 1))


class Network:
    """onnxruntime sessions for the requested modes, loaded once; thread-safe `evaluate`."""

    def __init__(
        self, weights: str | os.PathLike | None = None, modes=MODES, threads: int | None = None, progress=None
    ):
        """Load the weights (`weights_mod.resolve_weights_dir` order), export the ONNX models on first use
        (`progress(done, total, name)` reports it) and open a session per model of each of `modes`;
        `threads` sizes the shared pool (default `default_threads()`, only the first Network sets it)."""
        import onnxruntime as ort

        self.weights = weights_mod.load(weights)
        unknown = [m for m in modes if m not in MODES]
        if unknown:
            raise ValueError(f"mode: unknown {unknown[0]!r}; use one of {MODES}")
        # each model read once and checked against the sha256 recorded at export, then loaded from those bytes
        models = onnx_export.verified_models(self.weights, tuple(modes), progress)
        self.model_dir = onnx_export.onnx_cache_dir(self.weights)
        _set_global_pool(threads or default_threads())
        so = ort.SessionOptions()
        so.use_per_session_threads = False
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        so.log_severity_level = 3
        self.sessions: dict[str, list] = {}
        for mode in modes:
            self.sessions[mode] = [
                ort.InferenceSession(data, so, providers=["CPUExecutionProvider"]) for data in models[mode]
            ]
        self._local = threading.local()

    @property
    def weights_sha256(self) -> str:
        """sha256 of the loaded weights' values (`weights.PFNNWeights.sha256`)."""
        return self.weights.sha256

    def _run(self, sess, feeds: dict[str, np.ndarray]) -> np.ndarray:
        """One session call through I/O binding (half the cost of `run`): `feeds` maps input names to
        float32 `[rows, ...]` arrays; returns `y[rows, 311]` float32 (a copy). Bindings with their input and
        output buffers are kept per thread, session and batch size, so a call only copies the inputs in.

        Only the public API (`io_binding`, `bind_cpu_input`, `bind_output`, `run_with_iobinding`): calling
        the private `sess._sess.run_with_iobinding(binding._iobinding)` directly skips a few Python checks
        but measured no faster (onnxruntime 1.32, batch 1, constant mode, phase advancing, 12 interleaved
        runs of 2000 frames: public/private median 0.95-1.04 with 2 threads, 0.98-1.04 with 1, noise)."""
        rows = len(next(iter(feeds.values())))
        cache = getattr(self._local, "bindings", None)
        if cache is None:
            cache = self._local.bindings = {}
        key = (id(sess), rows)
        bound = cache.get(key)
        if bound is None:
            if len(cache) > 256:
                cache.clear()
            buffers = {name: np.empty(arr.shape, np.float32) for name, arr in feeds.items()}
            out = np.empty((rows, layout.Y_DIM), np.float32)
            binding = sess.io_binding()
            for name, buf in buffers.items():
                binding.bind_cpu_input(name, buf)
            binding.bind_output("y", "cpu", 0, np.float32, out.shape, out.ctypes.data)
            bound = cache[key] = (binding, buffers, out)
        binding, buffers, out = bound
        for name, arr in feeds.items():
            np.copyto(buffers[name], arr)
        sess.run_with_iobinding(binding)
        return out.copy()

    def evaluate(self, x: np.ndarray, phase_rad: np.ndarray, mode: str = "constant") -> np.ndarray:
        """`x[B,342]` float, `phase_rad[B]` -> `y[B,311]` float32."""
        if mode not in self.sessions:
            raise ValueError(f"mode: {mode!r} not loaded; loaded modes are {sorted(self.sessions)}")
        x = np.ascontiguousarray(x, np.float32)
        phase_rad = np.asarray(phase_rad, np.float64).reshape(-1)
        if x.ndim != 2 or x.shape[1] != layout.X_DIM or len(phase_rad) != len(x):
            raise ValueError(f"x must be [B,{layout.X_DIM}] with one phase per row; got {x.shape}, {phase_rad.shape}")
        sessions = self.sessions[mode]
        if mode == "cubic":
            coef = weights_mod.catmull_rom_coefficients(phase_rad).astype(np.float32)
            return self._run(sessions[0], {"x": x, "coef": coef})
        if mode == "constant":
            groups = phase_bin(phase_rad, weights_mod.N_BINS)
            mix = None
        else:
            groups, mix = linear_mix(phase_rad)
            mix = mix.astype(np.float32)
        if len(x) == 1:
            feeds = {"x": x} if mix is None else {"x": x, "mix2": mix}
            return self._run(sessions[int(groups[0])], feeds)
        y = np.empty((len(x), layout.Y_DIM), np.float32)
        order = np.argsort(groups, kind="stable")
        sorted_groups = groups[order]
        starts = np.flatnonzero(np.r_[True, sorted_groups[1:] != sorted_groups[:-1]])
        ends = np.r_[starts[1:], len(order)]
        for s, e in zip(starts, ends):
            rows = order[s:e]
            feeds = {"x": np.ascontiguousarray(x[rows])}
            if mix is not None:
                feeds["mix2"] = np.ascontiguousarray(mix[rows])
            y[rows] = self._run(sessions[int(sorted_groups[s])], feeds)
        return y


_SHARED: dict[tuple, Network] = {}
_SHARED_LOCK = threading.Lock()


def shared_network(weights: str | os.PathLike | None = None, modes=MODES) -> Network:
    """One Network per (weights directory, modes) per process."""
    key = (str(weights_mod.resolve_weights_dir(weights)), tuple(modes))
    with _SHARED_LOCK:
        if key not in _SHARED:
            _SHARED[key] = Network(weights, modes)
        return _SHARED[key]
