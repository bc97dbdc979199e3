"""The PFNN forward pass on onnxruntime (CPU), in three phase modes, for a batch of characters.

`Network.evaluate(x[B,342], phase_rad[B], mode) -> y[B,311]`. Constant and linear mode group the batch by
phase bin (one call per distinct bin) or, for batches spread over many bins, run the cubic model with each
row's bin as spline coefficients; cubic mode is one call whatever the phases. Models are float32 or int8
(`precision`, `onnx_int8`); thread pools never spin (`threads`). `evaluate_reference` is
the float64 numpy definition every mode is tested against.
"""

from __future__ import annotations

import math
import os
import threading

import numpy as np

from . import layout, onnx_export
from . import threads as threads_mod
from . import weights as weights_mod

MODES = ("constant", "linear", "cubic")
TWO_PI = 2.0 * np.pi
DEFAULT_PRECISION = "int8"  # passes the whole quality table like float32 (docs/engine.md "Reduced precision")
# A character's numbers never depend on which other rows share its batch (a request run alone, sharded across
# servers, or stepping beside other requests): the model a row runs is chosen by its mode and the precision
# alone, never by the batch's size or spread. Measured, and given up for it: running spread constant/linear
# batches through the wide cubic product (about 2x faster at batch 64, but its bits differ from the per-bin
# models'), and float32 for int8 cubic batches of 16+ rows (58 against 46 us per row at batch 64).
# Which precisions' rows are also independent of the rest of *one call* (whatever rows share the session run,
# with 1 or 2 onnxruntime threads): int8's MatMulNBits quantizes activations per row (tests/test_precision.py).
# float32 cubic rows with 2 threads differ in the last bits with the batch (about 1 row in 2,400), so lanes of
# different requests share a call only at int8 (`controller.Controller._evaluate`).
ROWS_INDEPENDENT = frozenset({"int8"})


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


def default_precision() -> str:
    """`PFNN_PRECISION` (one of `onnx_export.PRECISIONS`) if set, else `DEFAULT_PRECISION`."""
    return onnx_export.check_precision(os.environ.get("PFNN_PRECISION") or DEFAULT_PRECISION)


class Network:
    """onnxruntime sessions for the requested modes at one precision, loaded once; thread-safe `evaluate`."""

    def __init__(
        self,
        weights: str | os.PathLike | None = None,
        modes=MODES,
        threads: int | None = None,
        progress=None,
        precision: str | None = None,
    ):
        """Load the weights (`weights_mod.resolve_weights_dir` order), export the ONNX models on first use
        (`progress(done, total, name)` reports it) and open a session per model of each of `modes`;
        `threads` intra-op threads per session (default `threads.default_threads()`, never spinning);
        `precision` one of `onnx_export.PRECISIONS` (default `default_precision()`)."""
        import onnxruntime as ort

        self.weights = weights_mod.load(weights)
        unknown = [m for m in modes if m not in MODES]
        if unknown:
            raise ValueError(f"mode: unknown {unknown[0]!r}; use one of {MODES}")
        self.precision = onnx_export.check_precision(precision or default_precision())
        self.threads = max(1, int(threads or threads_mod.default_threads()))
        # a row's bits never depend on which rows share its session call (ROWS_INDEPENDENT)
        self.rows_independent = self.precision in ROWS_INDEPENDENT
        loaded = tuple(modes)
        # each model read once and checked against the sha256 recorded at export, then loaded from those bytes
        models = onnx_export.verified_models(self.weights, loaded, progress, self.precision)
        self.model_dir = onnx_export.onnx_cache_dir(self.weights)
        so = threads_mod.session_options(self.threads)

        def session(data):
            return ort.InferenceSession(data, so, providers=["CPUExecutionProvider"])

        self.sessions: dict[str, list] = {mode: [session(d) for d in models[mode]] for mode in loaded}
        self.modes = tuple(modes)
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
        """`x[B,342]` float, `phase_rad[B]` (radians) -> `y[B,311]` float32.

        Constant and linear mode run one model per distinct bin (pair) of the batch, cubic mode the one cubic
        model, all at the network's precision: a row's result does not depend on the rest of the batch."""
        if mode not in self.modes:
            raise ValueError(f"mode: {mode!r} not loaded; loaded modes are {sorted(self.modes)}")
        x = np.ascontiguousarray(x, np.float32)
        phase_rad = np.asarray(phase_rad, np.float64).reshape(-1)
        if x.ndim != 2 or x.shape[1] != layout.X_DIM or len(phase_rad) != len(x):
            raise ValueError(f"x must be [B,{layout.X_DIM}] with one phase per row; got {x.shape}, {phase_rad.shape}")
        sessions = self.sessions[mode]
        if len(x) == 1 and mode != "cubic":
            return self._evaluate_one(x, float(phase_rad[0]), mode)
        if mode == "cubic":
            coef = weights_mod.catmull_rom_coefficients(phase_rad).astype(np.float32)
            return self._run(sessions[0], {"x": x, "coef": coef})
        if mode == "constant":
            groups = phase_bin(phase_rad, weights_mod.N_BINS)
            mix = None
        else:
            groups, mix = linear_mix(phase_rad)
            mix = mix.astype(np.float32)
        order = np.argsort(groups, kind="stable")
        sorted_groups = groups[order]
        starts = np.flatnonzero(np.r_[True, sorted_groups[1:] != sorted_groups[:-1]])
        y = np.empty((len(x), layout.Y_DIM), np.float32)
        ends = np.r_[starts[1:], len(order)]
        for s, e in zip(starts, ends):
            rows = order[s:e]
            feeds = {"x": np.ascontiguousarray(x[rows])}
            if mix is not None:
                feeds["mix2"] = np.ascontiguousarray(mix[rows])
            y[rows] = self._run(sessions[int(sorted_groups[s])], feeds)
        return y

    def _evaluate_one(self, x: np.ndarray, phase: float, mode: str) -> np.ndarray:
        """Batch 1, constant or linear: the bin (pair) in Python floats (`phase_bin` / `linear_mix` to the
        bit: Python's float `%` and numpy's `mod` both take the divisor's sign), one call."""
        p = phase % TWO_PI
        if mode == "constant":
            n = weights_mod.N_BINS
            return self._run(self.sessions[mode][int(p / TWO_PI * n) % n], {"x": x})
        s = p / TWO_PI * len(onnx_export.LINEAR_BINS)
        m = s - math.floor(s)
        mix = np.array([[1.0 - m, m]], np.float32)
        return self._run(self.sessions[mode][int(math.floor(s)) % len(onnx_export.LINEAR_BINS)], {"x": x, "mix2": mix})


_SHARED: dict[tuple, Network] = {}
_SHARED_LOCK = threading.Lock()


def shared_network(weights: str | os.PathLike | None = None, modes=MODES, precision: str | None = None) -> Network:
    """One Network per (weights directory, modes, precision) per process (precision: `default_precision()`)."""
    precision = onnx_export.check_precision(precision or default_precision())
    key = (str(weights_mod.resolve_weights_dir(weights)), tuple(modes), precision)
    with _SHARED_LOCK:
        if key not in _SHARED:
            _SHARED[key] = Network(weights, modes, precision=precision)
        return _SHARED[key]
