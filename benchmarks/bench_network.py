"""Inference speed per phase mode, batch size, thread count and precision, next to numpy's matmul of the
same shapes; and one thread against two under load from other processes.

    python benchmarks/bench_network.py [--json FILE] [--seconds 0.5] [--batches 1,16,64,256] [--no-load]

For each mode and batch (1, 16, 64, 256) it times `Network.evaluate` with the phase advancing as in a real
walk (about 0.73 bins per frame, so a new bin almost every frame and weights come from memory) and with the
phase held (cache-warm), for every configuration of threads (1 and the default, `threads.default_threads()`)
and precision (`onnx_export.PRECISIONS`), interleaved in rounds so that load from other processes falls on
all of them alike (the median round counts). The bound is numpy's float32 matmul chain with the same shapes
(one weight set for constant, 2 side by side for linear, 4 for cubic), measured in the same run with
numpy's default threads; rows with one thread, batch 1, phase advancing also carry `bound_1t_us_per_char_frame`:
the same chain on one OpenBLAS thread through the same bin sequence (a new bin's weights each frame).
`model_calls`: the session calls one `evaluate` of the row makes (distinct bins or pairs of its phases, the
advancing walk's mean; cubic 1), and `us_per_model_call` its time per call: a spread constant batch of 64 makes
about 34 calls, each streaming one bin's weights whatever its rows. Constant mode is measured on both its routes
(`route`: "bins", "control_points", `routes.py`); its targets count the route a request of `batch` constant-mode
characters takes (`routes.route_for`; `auto_route: true` on those rows).

`loaded`: constant and cubic mode, batch 1 and 64, phase advancing, quiet and then with two busy-loop
processes running (started and ended here, each ends itself after 120 s at the latest), 1 thread and the
default, default precision.

JSON `{"rows": [{"mode", "batch", "phase", "threads", "precision", "us_per_char_frame",
"bound_us_per_char_frame", "model_calls", "us_per_model_call", ["bound_1t_us_per_char_frame"], ["route",
"auto_route"]}], "loaded": [...],
"targets": [...], "default_precision", "int8_mixed_form" (`onnx_int8.mixed_form`: the int8 linear and cubic models'
form on this CPU), "peak_rss_mb"}`.
"""

from __future__ import annotations

import argparse
import ctypes
import glob
import json
import os
import resource
import statistics
import subprocess
import sys
import time

import numpy as np

from pfnn_locomotion.engine import layout, network, onnx_export, onnx_int8, routes, threads
from pfnn_locomotion.engine import weights as W

WALK_PHASE_STEP = 2 * np.pi * 0.0146  # rad per frame at 1.75 steps/s (two steps per cycle)
WIDTH = {"constant": 1, "linear": 2, "cubic": 4}
# Measured on these 2-core machines (issue 2): the reference C++ runtime's predict(), Eigen, one thread.
REFERENCE_CPP_MS = {"constant": 0.064, "linear": 0.36, "cubic": 0.53}
# issue 14's targets at the default precision: batch 1, 1 thread, advancing, over bound_1t; batch 64 over bound
TARGET_1T = {"constant": 0.6, "linear": 0.8, "cubic": 0.8}
TARGET_B64 = 2.0
ROUNDS = 3  # interleaved rounds per cell; each configuration gets seconds / ROUNDS per round
BUSY = "import time\nt = time.time()\nwhile time.time() - t < 120: pass"  # a busy loop that ends itself


def _openblas():
    """numpy's bundled OpenBLAS (to run the bound on one thread), or None."""
    libs = glob.glob(os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs", "*openblas*"))
    for path in libs:
        lib = ctypes.CDLL(path)
        for suffix in ("64_", ""):
            get = getattr(lib, f"scipy_openblas_get_num_threads{suffix}", None)
            set_ = getattr(lib, f"scipy_openblas_set_num_threads{suffix}", None)
            if get and set_:
                return get, set_
    return None


def timeit(fn, seconds):
    """Seconds per call of `fn` over about `seconds` (at least 5 calls, after one warm-up call)."""
    fn()
    n, t0 = 0, time.perf_counter()
    while True:
        fn()
        n += 1
        el = time.perf_counter() - t0
        if el >= seconds and n >= 5:
            return el / n


def _elu(h):
    return np.where(h > 0, h, np.expm1(np.minimum(h, 0)))


def _chain(x, Ws, width):
    """numpy's matmul chain: `x [B, 342]`, `Ws` 3 matrices `[in, width*out]`; per-row sum over the blocks."""
    batch = len(x)
    h = x @ Ws[0]
    h = h[:, :512] if width == 1 else h.reshape(batch, width, 512).sum(1)
    h = _elu(h) @ Ws[1]
    h = h[:, :512] if width == 1 else h.reshape(batch, width, 512).sum(1)
    return _elu(h) @ Ws[2]


def bound_fn(w, batch, width, rng):
    """numpy's float32 matmul chain with the shapes the model evaluates (one weight set, tiled `width` times)."""
    Ws = [np.ascontiguousarray(np.tile(Wk[0].T, (1, width))) for Wk, _ in w.layers()]
    x = rng.standard_normal((batch, layout.X_DIM)).astype(np.float32)
    return lambda: _chain(x, Ws, width)


def bound_1t_fn(w, mode, rng, start_phase):
    """Batch 1 with the phase advancing: constant mode's bin, linear mode's pair of bins side by side, or
    cubic mode's 4 control points, each frame (float32, `[in, width*out]` per weight set)."""
    layers = w.layers()
    if mode == "constant":
        sets = [[np.ascontiguousarray(Wk[i].T) for Wk, _ in layers] for i in range(W.N_BINS)]
    elif mode == "linear":
        bins, n = onnx_export.LINEAR_BINS, len(onnx_export.LINEAR_BINS)
        sets = [
            [np.ascontiguousarray(np.hstack([Wk[bins[j]].T, Wk[bins[(j + 1) % n]].T])) for Wk, _ in layers]
            for j in range(n)
        ]
    else:
        cp = W.recover_control_points(w)
        sets = [[np.ascontiguousarray(np.hstack([c.T for c in Wk]).astype(np.float32)) for Wk, _ in cp.layers]]
    x = rng.standard_normal((1, layout.X_DIM)).astype(np.float32)
    state = {"p": float(start_phase)}

    def run():
        p = state["p"]
        if mode == "constant":
            Ws = sets[int(network.phase_bin(np.array([p]), W.N_BINS)[0])]
        elif mode == "linear":
            Ws = sets[int(network.linear_mix(np.array([p]))[0][0])]
        else:
            Ws = sets[0]
        state["p"] = (p + WALK_PHASE_STEP) % (2 * np.pi)
        return _chain(x, Ws, WIDTH[mode])

    return run


def _caller(net, x, start, mode, phase_kind):
    state = {"p": start.copy()}

    def call():
        net.evaluate(x, state["p"], mode)
        if phase_kind == "advancing":
            state["p"] = np.mod(state["p"] + WALK_PHASE_STEP, 2 * np.pi)

    return call


def model_calls(start: np.ndarray, mode: str, phase_kind: str, frames: int = 120) -> float:
    """Session calls per `Network.evaluate` of the batch with phases `start` (`mode` a network key): its distinct
    bins (constant) or pairs (linear), one for cubic and constant's control points; the mean over `frames` frames
    of the advancing walk (each call streams its model's weights, whatever its rows)."""
    if mode in ("cubic", routes.CONSTANT_CONTROL):
        return 1.0
    steps = range(frames if phase_kind == "advancing" else 1)
    counts = []
    for f in steps:
        p = np.mod(start + f * WALK_PHASE_STEP, 2 * np.pi)
        groups = network.phase_bin(p, W.N_BINS) if mode == "constant" else network.linear_mix(p)[0]
        counts.append(len(np.unique(groups)))
    return float(np.mean(counts))


def interleaved(fns: dict, seconds: float) -> dict:
    """Median over ROUNDS rounds of each of `fns` (name -> fn), timed one after another in every round."""
    times: dict = {k: [] for k in fns}
    for _ in range(ROUNDS):
        for k, fn in fns.items():
            times[k].append(timeit(fn, seconds / ROUNDS))
    return {k: statistics.median(v) for k, v in times.items()}


def measure(w, nets, args, rng, blas) -> list[dict]:
    """The table's rows: every mode (constant on each of its routes) x batch x phase x (threads, precision); a
    mode's routes share its bound and are timed interleaved."""
    rows = []
    for mode in network.MODES:
        mode_routes = routes.ROUTES if mode == "constant" else (None,)
        for batch in [int(b) for b in args.batches.split(",")]:
            x = (w.Xmean + 0.5 * w.Xstd * rng.standard_normal((batch, layout.X_DIM))).astype(np.float32)
            start = rng.uniform(0, 2 * np.pi, batch)
            bound = timeit(bound_fn(w, batch, WIDTH[mode], rng), args.seconds) / batch * 1e6
            bound_1t = None
            if batch == 1 and blas:
                before = blas[0]()
                blas[1](1)
                bound_1t = timeit(bound_1t_fn(w, mode, rng, start[0]), args.seconds) * 1e6
                blas[1](before)
            keys = {route: routes.network_key(mode, route or "bins") for route in mode_routes}
            for phase_kind in ("advancing", "held"):
                fns = {
                    (cfg, route): _caller(net, x, start, key, phase_kind)
                    for route, key in keys.items()
                    for cfg, net in nets.items()
                }
                calls_of = {route: model_calls(start, key, phase_kind) for route, key in keys.items()}
                for ((n_threads, precision), route), t in interleaved(fns, args.seconds).items():
                    calls = calls_of[route]
                    row = {
                        "mode": mode,
                        "batch": batch,
                        "phase": phase_kind,
                        "threads": n_threads,
                        "precision": precision,
                        "us_per_char_frame": round(t / batch * 1e6, 2),
                        "bound_us_per_char_frame": round(bound, 2),
                        "model_calls": round(calls, 2),
                        "us_per_model_call": round(t / calls * 1e6, 1),
                    }
                    if bound_1t is not None and n_threads == 1 and phase_kind == "advancing":
                        row["bound_1t_us_per_char_frame"] = round(bound_1t, 2)
                    if route is not None:
                        row["route"], row["auto_route"] = route, route == routes.route_for("auto", batch)
                    rows.append(row)
    return rows


def measure_loaded(w, nets, precision, seconds, rng) -> list[dict]:
    """Quiet, then under two busy-loop processes: 1 thread against the default, `precision`."""
    cfgs = {cfg: net for cfg, net in nets.items() if cfg[1] == precision}
    cells = [(mode, batch) for mode in ("constant", "cubic") for batch in (1, 64)]
    inputs = {}
    for mode, batch in cells:
        x = (w.Xmean + 0.5 * w.Xstd * rng.standard_normal((batch, layout.X_DIM))).astype(np.float32)
        inputs[mode, batch] = (x, rng.uniform(0, 2 * np.pi, batch))

    def run_all():
        out = {}
        for mode, batch in cells:
            x, start = inputs[mode, batch]
            fns = {cfg: _caller(net, x, start, mode, "advancing") for cfg, net in cfgs.items()}
            for cfg, t in interleaved(fns, seconds).items():
                out[mode, batch, cfg[0]] = t / batch * 1e6
        return out

    quiet = run_all()
    busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(2)]
    try:
        time.sleep(0.5)
        loaded = run_all()
    finally:
        for p in busy:
            p.kill()
            p.wait()
    rows = []
    for mode, batch, n_threads in quiet:
        q, lo = quiet[mode, batch, n_threads], loaded[mode, batch, n_threads]
        rows.append(
            {
                "case": "loaded",
                "mode": mode,
                "batch": batch,
                "threads": n_threads,
                "precision": precision,
                "quiet_us_per_char_frame": round(q, 2),
                "loaded_us_per_char_frame": round(lo, 2),
                "loaded_over_quiet": round(lo / q, 2),
            }
        )
    return rows


def targets(rows: list[dict], precision: str) -> list[dict]:
    """issue 14's ratios at `precision` (the default): batch 1 / 1 thread / advancing and batch 64 / advancing."""
    out = []
    for r in rows:
        if r["precision"] != precision or r["phase"] != "advancing" or not r.get("auto_route", True):
            continue
        if r["batch"] == 1 and "bound_1t_us_per_char_frame" in r:
            ratio, limit, over = (
                r["us_per_char_frame"] / r["bound_1t_us_per_char_frame"],
                TARGET_1T[r["mode"]],
                "bound_1t",
            )
        elif r["batch"] == 64:
            ratio, limit, over = r["us_per_char_frame"] / r["bound_us_per_char_frame"], TARGET_B64, "bound"
        else:
            continue
        out.append(
            {
                "mode": r["mode"],
                **({"route": r["route"]} if "route" in r else {}),
                "batch": r["batch"],
                "threads": r["threads"],
                "over": over,
                "ratio": round(ratio, 2),
                "target": limit,
                "pass": bool(ratio <= limit),
            }
        )
    return out


def _label(r: dict) -> str:
    """A row's mode, with constant mode's route."""
    return f"{r['mode']} ({r['route']})" if "route" in r else r["mode"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json")
    ap.add_argument("--seconds", type=float, default=0.5)
    ap.add_argument("--weights")
    ap.add_argument("--batches", default="1,16,64,256")
    ap.add_argument("--precisions", default=",".join(onnx_export.PRECISIONS))
    ap.add_argument("--no-load", action="store_true", help="leave out the busy-loop measurement")
    args = ap.parse_args()
    w = W.load(args.weights)
    thread_counts = sorted({1, threads.default_threads()})
    precisions = args.precisions.split(",")
    nets = {(t, p): network.Network(args.weights, threads=t, precision=p) for t in thread_counts for p in precisions}
    default = network.default_precision() if network.default_precision() in precisions else precisions[0]
    rng = np.random.default_rng(0)
    blas = _openblas()
    rows = measure(w, nets, args, rng, blas)
    loaded = [] if args.no_load else measure_loaded(w, nets, default, args.seconds, rng)
    checks = targets(rows, default)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    head = f"{'mode (route)':25} {'batch':>5} {'phase':10} {'thr':>3} {'prec':5} {'us/char-frame':>14} {'bound':>8}"
    print(head + f" {'ratio':>6} {'bound_1t':>9} {'ratio_1t':>8}")
    for r in rows:
        line = (
            f"{_label(r):25} {r['batch']:5d} {r['phase']:10} {r['threads']:3d} {r['precision']:5} "
            f"{r['us_per_char_frame']:14.2f} {r['bound_us_per_char_frame']:8.2f} "
            f"{r['us_per_char_frame'] / r['bound_us_per_char_frame']:6.2f}"
        )
        if "bound_1t_us_per_char_frame" in r:
            b1 = r["bound_1t_us_per_char_frame"]
            line += f" {b1:9.2f} {r['us_per_char_frame'] / b1:8.2f}"
        print(line)
    for r in loaded:
        print(
            f"loaded {r['mode']:9} batch {r['batch']:3d} threads {r['threads']} {r['precision']}: quiet "
            f"{r['quiet_us_per_char_frame']:.1f} us, two busy loops {r['loaded_us_per_char_frame']:.1f} us "
            f"(x{r['loaded_over_quiet']:.2f})"
        )
    for c in checks:
        print(
            f"target {_label(c):25} batch {c['batch']:3d} threads {c['threads']}: {c['ratio']:.2f} over {c['over']} "
            f"(<= {c['target']}) {'PASS' if c['pass'] else 'FAIL'}  [{default}]"
        )
    print(
        f"int8 linear and cubic form on this CPU: {onnx_int8.mixed_form()}; "
        f"peak RSS {peak:.0f} MB; reference C++ predict() (quoted, batch 1, 1 thread): "
        + ", ".join(f"{m} {v * 1000:.0f} us" for m, v in REFERENCE_CPP_MS.items())
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(
                {
                    "rows": rows,
                    "loaded": loaded,
                    "targets": checks,
                    "default_precision": default,
                    "int8_mixed_form": onnx_int8.mixed_form(),
                    "peak_rss_mb": round(peak, 1),
                },
                f,
                indent=1,
            )


if __name__ == "__main__":
    main()
