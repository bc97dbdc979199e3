"""Inference speed per phase mode and batch size, next to the bare numpy matmul of the same shapes.

    python benchmarks/bench_network.py [--json FILE] [--seconds 0.5]

For each mode and batch (1, 16, 64, 256) it times `Network.evaluate` with the phase advancing as in a real
walk (about 0.73 bins per frame, so a new bin almost every frame and weights come from memory) and with
the phase held (cache-warm). The bound is numpy's matmul chain with the same shapes (one weight set for
constant, 2 side by side for linear, 4 for cubic), measured in the same run. Prints a table, writes JSON
`{"rows": [{"mode", "batch", "phase", "us_per_char_frame", "bound_us_per_char_frame"}], "peak_rss_mb"}`.
"""

from __future__ import annotations

import argparse
import json
import resource
import time

import numpy as np

from pfnn_locomotion.engine import layout, network
from pfnn_locomotion.engine import weights as W

WALK_PHASE_STEP = 2 * np.pi * 0.0146  # rad per frame at 1.75 steps/s (two steps per cycle)
WIDTH = {"constant": 1, "linear": 2, "cubic": 4}
# Measured on these 2-core machines (issue 2): the reference C++ runtime's predict(), Eigen, one thread.
REFERENCE_CPP_MS = {"constant": 0.064, "linear": 0.36, "cubic": 0.53}


def timeit(fn, seconds):
    fn()
    n, t0 = 0, time.perf_counter()
    while True:
        fn()
        n += 1
        el = time.perf_counter() - t0
        if el >= seconds and n >= 5:
            return el / n


def bound_fn(w, batch, width, rng):
    """numpy's float32 matmul chain with the shapes the model evaluates (weights pre-folded, one set)."""
    Ws = [np.ascontiguousarray(np.tile(Wk[0].T, (1, width))) for Wk, _ in w.layers()]
    x = rng.standard_normal((batch, layout.X_DIM)).astype(np.float32)

    def run():
        h = x @ Ws[0]
        h = h[:, :512] if width == 1 else h.reshape(batch, width, 512).sum(1)
        h = np.where(h > 0, h, np.expm1(np.minimum(h, 0)))
        h = h @ Ws[1]
        h = h[:, :512] if width == 1 else h.reshape(batch, width, 512).sum(1)
        h = np.where(h > 0, h, np.expm1(np.minimum(h, 0)))
        return h @ Ws[2]

    return run


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json")
    ap.add_argument("--seconds", type=float, default=0.5)
    ap.add_argument("--weights")
    ap.add_argument("--batches", default="1,16,64,256")
    args = ap.parse_args()
    w = W.load(args.weights)
    net = network.Network(args.weights)
    rng = np.random.default_rng(0)
    rows = []
    for mode in network.MODES:
        for batch in [int(b) for b in args.batches.split(",")]:
            x = (w.Xmean + 0.5 * w.Xstd * rng.standard_normal((batch, layout.X_DIM))).astype(np.float32)
            start = rng.uniform(0, 2 * np.pi, batch)
            bound = timeit(bound_fn(w, batch, WIDTH[mode], rng), args.seconds) / batch * 1e6
            for phase_kind in ("advancing", "held"):
                state = {"p": start.copy()}

                def call(x=x, state=state, mode=mode, phase_kind=phase_kind):
                    net.evaluate(x, state["p"], mode)
                    if phase_kind == "advancing":
                        state["p"] = np.mod(state["p"] + WALK_PHASE_STEP, 2 * np.pi)

                t = timeit(call, args.seconds)
                rows.append(
                    {
                        "mode": mode,
                        "batch": batch,
                        "phase": phase_kind,
                        "us_per_char_frame": round(t / batch * 1e6, 2),
                        "bound_us_per_char_frame": round(bound, 2),
                    }
                )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{'mode':9} {'batch':>5} {'phase':10} {'us/char-frame':>14} {'numpy bound':>12} {'ratio':>6}")
    for r in rows:
        print(
            f"{r['mode']:9} {r['batch']:5d} {r['phase']:10} {r['us_per_char_frame']:14.2f} "
            f"{r['bound_us_per_char_frame']:12.2f} {r['us_per_char_frame'] / r['bound_us_per_char_frame']:6.2f}"
        )
    print(
        f"peak RSS {peak:.0f} MB; reference C++ predict() (quoted, batch 1): "
        + ", ".join(f"{m} {v * 1000:.0f} us" for m, v in REFERENCE_CPP_MS.items())
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "peak_rss_mb": round(peak, 1)}, f, indent=1)


if __name__ == "__main__":
    main()
