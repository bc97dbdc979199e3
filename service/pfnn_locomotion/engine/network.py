"""The PFNN forward pass on onnxruntime (CPU), in three phase modes, for a batch of characters.

`Network.evaluate(x[B,342], phase_rad[B], mode) -> y[B,311]` (`evaluate_into`: the frame loop's unchecked form
into its own buffer). Constant and linear mode group the batch by phase bin (one call per distinct bin or pair);
cubic mode is one call whatever the phases, and so is constant mode's control-point route (`routes.py`).
Models are float32 or int8
(`precision`, `onnx_int8`); a constant or linear batch's calls are shared with the network's helper threads
(`threads.Spread`), a wide cubic batch runs on onnxruntime's own non-spinning pool (`threads`). `evaluate_reference` is
the float64 numpy definition every mode is tested against.
"""

from __future__ import annotations

import functools
import math
import os
import threading

import numpy as np

from . import kernels, layout, onnx_export
from . import threads as threads_mod
from . import weights as weights_mod
from .routes import CONSTANT_CONTROL

MODES = ("constant", "linear", "cubic")
TWO_PI = 2.0 * np.pi
DEFAULT_PRECISION = "int8"  # passes the whole quality table like float32 (docs/engine.md "Reduced precision")
# A character's numbers never depend on which other rows share its batch (a request run alone, sharded across
# servers, or stepping beside other requests): the model a row runs is chosen by its mode, its request's
# constant-mode route (`routes.py`: a crowd's constant rows take the wide cubic product at their bins' phases,
# pinned per request) and the precision alone, never by the batch's size or spread. Measured, and given up for
# it: float32 for int8 cubic batches of 16+ rows (58 against 46 us per row at batch 64).
# Which precisions' rows are also independent of the rest of *one call* (whatever rows share the session run,
# and whichever thread runs it): int8 quantizes activations per row (`onnx_int8`; tests/test_precision.py).
# float32 cubic rows differ in the last bits with the batch (measured with 2 onnxruntime threads: about 1 row in
# 2,400), so lanes of different requests share a call only at int8 (`controller.Controller._evaluate`).
ROWS_INDEPENDENT = frozenset({"int8"})
# I/O bindings kept per thread (`Network._bound`): one per session and row count; buffers of at most this many rows
MAX_BINDINGS, MAX_BUFFER_ROWS = 4096, 4096
# up to this many rows, constant/linear bins are found and grouped in Python (`_evaluate_small`); from 4 rows the
# compiled grouping costs less (measured without the session calls: 8 rows 72 against 93 us, 16 rows 101 against 140)
SMALL_BATCH = 3
# A constant or linear batch's one-bin (pair) calls are spread over the network's threads (`threads.Spread`) from
# this many calls: below, waking a helper and handing the GIL back and forth cost more than the second core gives
# (measured on 2 cores: 2 bins 0.75x one thread). A cubic batch of this many rows runs the cubic session with
# onnxruntime's own pool of `threads` (one call, no GIL between its threads: in a server process, where other
# requests' Python holds the GIL, cut into chunks on `Spread` it lost to that pool, 128 rows 4.96 against 3.73 s);
# fewer rows, the one-thread session (batch 1: 186-257 us against 184-320 with 2 threads).
SPREAD_MIN_CALLS, WIDE_CUBIC_ROWS = 4, 8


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
        `threads` (default `threads.default_threads()`): a constant or linear batch's calls are spread over the
        caller's and `threads - 1` helper threads, each session on its caller's thread alone, and a wide cubic
        batch runs a cubic session with onnxruntime's own pool of `threads` (never spinning);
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
        one = threads_mod.session_options(1)

        def session(data, so=one):
            return ort.InferenceSession(data, so, providers=["CPUExecutionProvider"])

        self.sessions: dict[str, list] = {mode: [session(d) for d in models[mode]] for mode in loaded}
        # the cubic model once more with onnxruntime's own pool of `threads` for wide batches (`WIDE_CUBIC_ROWS`)
        wide = self.threads > 1 and "cubic" in loaded
        self._cubic_wide = session(models["cubic"][0], threads_mod.session_options(self.threads)) if wide else None
        self.modes = tuple(modes)
        # the network keys `evaluate` takes: the loaded modes, and constant mode's control-point route with cubic
        self.keys = self.modes + ((CONSTANT_CONTROL,) if "cubic" in loaded else ())
        self._bin_coef = weights_mod.bin_spline_matrix().astype(np.float32)
        self._local = threading.local()
        self._spread = threads_mod.Spread(self.threads)

    @property
    def weights_sha256(self) -> str:
        """sha256 of the loaded weights' values (`weights.PFNNWeights.sha256`)."""
        return self.weights.sha256

    def _bound(self, sess, rows: int, second: str | None):
        """`(run, x, second, y)` for a call of `sess` on `rows` rows: `run()` runs it through its I/O binding,
        bound once, and the buffers it reads and writes. Buffers are per thread and row count, shared by every
        session's binding of that size (a call copies its rows in and its result out before the next), so a batch
        spread over many bins keeps its bindings: none is made again while the cache holds (at most
        `MAX_BINDINGS` bindings and `MAX_BUFFER_ROWS` rows of buffers per thread; over either, all are dropped).

        `run` is onnxruntime's own call under `InferenceSession.run_with_iobinding` (`sess._sess.run_with_iobinding(
        binding._iobinding, None)`), which that method makes for a CPU session after its checks (the binding's
        session, WebGPU graph capture: a pybind call of its own); they cost about 4 us a call (onnxruntime 1.32,
        measured in the frame loop, docs/engine.md), more than the rest of the call's Python. Where those
        attributes are missing (another onnxruntime), the public method.
        """
        local = self._local
        cache = getattr(local, "bindings", None)
        if cache is None:
            cache = local.bindings = {}
            local.buffers, local.keep = {}, {}
        key = (id(sess), rows)
        bound = cache.get(key)
        if bound is not None:
            return bound
        buffers = local.buffers
        if len(cache) >= MAX_BINDINGS or sum(buffers) + rows > MAX_BUFFER_ROWS:
            cache.clear()  # the bindings keep their own buffers alive until they go
            buffers.clear()
            local.keep.clear()
        bufs = buffers.get(rows)
        if bufs is None:
            bufs = buffers[rows] = {
                "x": np.zeros((rows, layout.X_DIM), np.float32),
                "mix2": np.zeros((rows, 2), np.float32),
                "coef": np.zeros((rows, 4), np.float32),
                "y": np.zeros((rows, layout.Y_DIM), np.float32),
            }
        binding = sess.io_binding()
        binding.bind_cpu_input("x", bufs["x"])
        if second is not None:
            binding.bind_cpu_input(second, bufs[second])
        out = bufs["y"]
        binding.bind_output("y", "cpu", 0, np.float32, out.shape, out.ctypes.data)
        inner, ib = getattr(sess, "_sess", None), getattr(binding, "_iobinding", None)
        if inner is not None and ib is not None and hasattr(inner, "run_with_iobinding"):
            run = functools.partial(inner.run_with_iobinding, ib, None)
        else:
            run = functools.partial(sess.run_with_iobinding, binding)
        local.keep[key] = binding  # holds its buffers (and its C binding) while `run` may be called
        bound = cache[key] = (run, bufs["x"], None if second is None else bufs[second], out)
        return bound

    def evaluate(self, x: np.ndarray, phase_rad: np.ndarray, mode: str = "constant") -> np.ndarray:
        """`x[B,342]` float, `phase_rad[B]` (radians) -> `y[B,311]` float32.

        Constant and linear mode run one model per distinct bin (pair) of the batch, cubic mode the one cubic
        model, `CONSTANT_CONTROL` (constant mode's control-point route) the cubic model with each row's bin's
        coefficients, all at the network's precision: a row's result does not depend on the rest of the batch."""
        if mode not in self.keys:
            raise ValueError(f"mode: {mode!r} not loaded; loaded are {sorted(self.keys)}")
        x = np.ascontiguousarray(x, np.float32)
        phase_rad = np.asarray(phase_rad, np.float64).reshape(-1)
        if x.ndim != 2 or x.shape[1] != layout.X_DIM or len(phase_rad) != len(x):
            raise ValueError(f"x must be [B,{layout.X_DIM}] with one phase per row; got {x.shape}, {phase_rad.shape}")
        return self.evaluate_into(x, phase_rad, mode, np.empty((len(x), layout.Y_DIM), np.float32))

    def evaluate_into(self, x: np.ndarray, phase_rad: np.ndarray, mode: str, out: np.ndarray) -> np.ndarray:
        """`evaluate` into `out [B,311]` float32, unchecked (the frame loop's own buffers): `x [B,342]` float32
        C-contiguous, `phase_rad [B]` float64, `mode` a loaded mode. Returns `out`. A constant or linear batch's session
        calls (one per bin or pair) are shared with the network's helper threads (`threads.Spread`); a cubic batch
        of `WIDE_CUBIC_ROWS` or more runs on the cubic session of `threads` onnxruntime threads."""
        B = len(x)
        if mode == "cubic" or mode == CONSTANT_CONTROL:
            wide = self._cubic_wide is not None and B >= WIDE_CUBIC_ROWS
            run, xb, cb, yb = self._bound(self._cubic_wide if wide else self.sessions["cubic"][0], B, "coef")
            np.copyto(xb, x)
            if mode == "cubic":  # compiled: 0.6 us at 1 row, 0.8 at 8 (Python floats 3.4, 22)
                kernels.spline_coefficients(phase_rad, cb)
            else:
                kernels.bin_coefficients(phase_rad, weights_mod.N_BINS, self._bin_coef, cb)
            run()
            np.copyto(out, yb)
            return out
        sessions = self.sessions[mode]
        if B == 1:
            # the bin (pair) in Python floats (`phase_bin` / `linear_mix` to the bit: Python's float `%` and
            # numpy's `mod` both take the divisor's sign)
            p = float(phase_rad[0]) % TWO_PI
            if mode == "constant":
                sess = sessions[int(p / TWO_PI * weights_mod.N_BINS) % weights_mod.N_BINS]
                run, xb, _, yb = self._bound(sess, 1, None)
            else:
                s = p / TWO_PI * len(onnx_export.LINEAR_BINS)
                m = s - math.floor(s)
                sess = sessions[int(math.floor(s)) % len(onnx_export.LINEAR_BINS)]
                run, xb, mb, yb = self._bound(sess, 1, "mix2")
                mb[0, 0], mb[0, 1] = 1.0 - m, m  # as np.array([[1 - m, m]], np.float32)
            np.copyto(xb, x)
            run()
            np.copyto(out, yb)
            return out
        if B <= SMALL_BATCH:
            return self._evaluate_small(x, phase_rad, mode, out)
        # bins (pairs) and mixes compiled, `phase_bin` / `linear_mix` to the bit
        linear = mode == "linear"
        groups, mix64 = np.empty(B, np.int64), np.empty((B, 2), np.float32)
        n_groups = len(onnx_export.LINEAR_BINS) if linear else weights_mod.N_BINS
        kernels.phase_groups(phase_rad, n_groups, linear, groups, mix64)
        mix, second = (mix64, "mix2") if linear else (None, None)
        order = np.argsort(groups, kind="stable")
        sg = groups[order].tolist()
        starts = [0] + [i for i in range(1, B) if sg[i] != sg[i - 1]]  # Python: np.r_ & co cost ~20 us here
        ends = starts[1:] + [B]

        def group(i: int):
            s, e = starts[i], ends[i]
            rows = order[s:e]
            run, xb, mb, yb = self._bound(sessions[sg[s]], e - s, second)
            x.take(rows, 0, out=xb, mode="clip")  # rows are valid: "raise" would buffer `out`
            if mix is not None:
                mix.take(rows, 0, out=mb, mode="clip")
            run()
            return functools.partial(out.__setitem__, rows, yb)

        self._spread.run(len(starts), group, SPREAD_MIN_CALLS, mode)
        return out

    def _evaluate_small(self, x: np.ndarray, phase_rad: np.ndarray, mode: str, out: np.ndarray) -> np.ndarray:
        """`evaluate_into` for a few rows in constant or linear mode (the scheduler's batch of single characters):
        bins (pairs) and mixes in Python floats (as `evaluate_into`'s batch-1 path: `phase_bin` / `linear_mix`
        to the bit), rows grouped by them in a dict, a group holding every row copied in and out whole."""
        sessions = self.sessions[mode]
        groups: dict[int, list[int]] = {}
        mixes = []
        if mode == "constant":
            n = weights_mod.N_BINS
            for r, p in enumerate(phase_rad.tolist()):
                groups.setdefault(int(p % TWO_PI / TWO_PI * n) % n, []).append(r)
        else:
            n = len(onnx_export.LINEAR_BINS)
            for r, p in enumerate(phase_rad.tolist()):
                s = p % TWO_PI / TWO_PI * n
                mixes.append(s - math.floor(s))
                groups.setdefault(int(math.floor(s)) % n, []).append(r)
        second = None if mode == "constant" else "mix2"
        for g, rows in groups.items():  # at most SMALL_BATCH groups: below SPREAD_MIN_CALLS, never shared
            run, xb, mb, yb = self._bound(sessions[g], len(rows), second)
            if len(rows) == len(x):
                np.copyto(xb, x)
            else:
                x.take(rows, 0, out=xb)
            if mb is not None:
                for i, r in enumerate(rows):
                    mb[i, 0], mb[i, 1] = 1.0 - mixes[r], mixes[r]
            run()
            if len(rows) == len(x):
                np.copyto(out, yb)
            else:
                out[rows] = yb
        return out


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
