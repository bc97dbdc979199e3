"""int8 model forms side by side: one session per mode and form, one (or `--threads`) onnxruntime thread, M rows.

    python benchmarks/bench_int8_forms.py [--rows 1,8,64] [--threads 1] [--seconds 1.5] [--json FILE]

Forms (`onnx_int8.FORMS`, built here from the same code as the cached models): `blocks` (MatMulNBits, weights
in blocks of 32, activations per row and block), `integer` (per-row quantization in the graph feeding
MatMulIntegerToFloat) and `vnni` (the same with 8-bit activations x int8 weights on every layer: exact only on a
CPU with VNNI, `onnx_int8.has_vnni`; elsewhere its products saturate and its error shows it), beside float32
(`onnx_export`); constant mode is bin 7, linear the pair of bins 5 and
10 with mix 0.5, cubic the 4 control points at equal weights. Each call goes through an I/O binding as
`Network` does, the forms interleaved, the best call of each kept (load from other processes only adds).
Also per form: joint positions (`layout.Y_JOINT_POS`, cm) against float32 on 64 inputs Xmean + 0.5 Xstd noise,
and whether each row's bits equal the row run alone and in slices (with 1 and 2 threads).

JSON `{"rows": [{"mode", "form", "threads", "us_per_call": {M: us}, "joint_mean_cm", "joint_max_cm",
"rows_independent"}]}`.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import onnxruntime as ort

from pfnn_locomotion.engine import layout, onnx_export, onnx_int8, threads
from pfnn_locomotion.engine import weights as W

BIN, PAIR = 7, (5, 10)
SECOND = {"constant": None, "linear": "mix2", "cubic": "coef"}
WIDTH = {"constant": 1, "linear": 2, "cubic": 4}


def models(w) -> dict:
    """(mode, form) -> serialized model."""
    raw = [(Wk.astype(np.float64), bk.astype(np.float64)) for Wk, bk in w.layers()]
    norm = (w.Xmean, w.Xstd, w.Ymean, w.Ystd)
    fp, q = onnx_export.fold_normalisation(raw, *norm), onnx_int8.fold_output(raw, w.Ystd, w.Ymean)
    cp = W.recover_control_points(w)
    fpc, qc = onnx_export.fold_normalisation(cp.layers, *norm), onnx_int8.fold_output(cp.layers, w.Ystd, w.Ymean)
    pair = list(PAIR)
    out = {
        ("constant", "fp32"): onnx_export.constant_model([(a[BIN], b[BIN]) for a, b in fp], "c"),
        ("linear", "fp32"): onnx_export.mixed_model([(a[pair], b[pair]) for a, b in fp], 2, "mix2", "l"),
        ("cubic", "fp32"): onnx_export.mixed_model(fpc, 4, "coef", "k"),
    }
    for form in onnx_int8.FORMS:
        out["constant", form] = onnx_int8.constant_model([(a[BIN], b[BIN]) for a, b in q], w.Xmean, w.Xstd, "c", form)
        out["linear", form] = onnx_int8.mixed_model(
            [(a[pair], b[pair]) for a, b in q], w.Xmean, w.Xstd, 2, "mix2", "l", form
        )
        out["cubic", form] = onnx_int8.mixed_model(qc, w.Xmean, w.Xstd, 4, "coef", "k", form)
    return {k: m.SerializeToString() for k, m in out.items()}


def session(data: bytes, n_threads: int):
    return ort.InferenceSession(data, threads.session_options(n_threads), providers=["CPUExecutionProvider"])


def feeds(mode: str, x: np.ndarray) -> dict:
    f = {"x": np.ascontiguousarray(x)}
    second = SECOND[mode]
    if second:
        f[second] = np.full((len(x), WIDTH[mode]), 1.0 / WIDTH[mode], np.float32)
    return f


def bound_call(sess, feed: dict):
    """`run()` through an I/O binding of `feed`, and what it keeps alive."""
    binding = sess.io_binding()
    for name, arr in feed.items():
        binding.bind_cpu_input(name, arr)
    y = np.zeros((len(feed["x"]), layout.Y_DIM), np.float32)
    binding.bind_output("y", "cpu", 0, np.float32, y.shape, y.ctypes.data)
    return (lambda: sess.run_with_iobinding(binding)), (binding, feed, y)


def best_times(sessions: dict, mode: str, x: np.ndarray, seconds: float) -> dict:
    """form -> best seconds per call on the rows `x`, the forms interleaved for `seconds`."""
    calls = {k: bound_call(s, feeds(mode, x)) for k, s in sessions.items()}
    best = dict.fromkeys(calls, float("inf"))
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        for k, (run, _) in calls.items():
            t = time.perf_counter()
            run()
            best[k] = min(best[k], time.perf_counter() - t)
    return best


def independent(data: bytes, mode: str, x: np.ndarray) -> bool:
    """Each row's bits equal alone, in slices and together, with 1 and 2 threads."""
    for n_threads in (1, 2):
        s = session(data, n_threads)
        together = s.run(None, feeds(mode, x))[0]
        sliced = np.concatenate([s.run(None, feeds(mode, x[a:b]))[0] for a, b in ((0, 5), (5, 13), (13, len(x)))])
        alone = np.concatenate([s.run(None, feeds(mode, x[r : r + 1]))[0] for r in range(0, len(x), 7)])
        if not (np.array_equal(together, sliced) and np.array_equal(together[::7], alone)):
            return False
    return True


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rows", default="1,8,64")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seconds", type=float, default=1.5)
    ap.add_argument("--json")
    args = ap.parse_args()
    w = W.load(None)
    rows_m = [int(r) for r in args.rows.split(",")]
    x = w.Xmean + 0.5 * w.Xstd * np.random.default_rng(3).standard_normal((max(64, *rows_m), layout.X_DIM))
    x = x.astype(np.float32)
    built = models(w)
    forms = ("fp32", *onnx_int8.FORMS)
    out = []
    print(
        f"{'mode':9} {'form':8} " + " ".join(f"{'M=' + str(m):>9}" for m in rows_m) + "  joint mean/max cm  rows indep."
    )
    for mode in ("constant", "linear", "cubic"):
        sessions = {f: session(built[mode, f], args.threads) for f in forms}
        times = {m: best_times(sessions, mode, x[:m], args.seconds) for m in rows_m}
        ref = sessions["fp32"].run(None, feeds(mode, x[:64]))[0]
        for f in forms:
            d = np.abs(sessions[f].run(None, feeds(mode, x[:64]))[0] - ref)[:, layout.Y_JOINT_POS]
            row = {
                "mode": mode,
                "form": f,
                "threads": args.threads,
                "us_per_call": {m: round(times[m][f] * 1e6, 1) for m in rows_m},
                "joint_mean_cm": round(float(d.mean()), 3),
                "joint_max_cm": round(float(d.max()), 2),
                "rows_independent": independent(built[mode, f], mode, x[:64]),
            }
            out.append(row)
            cells = " ".join(f"{row['us_per_call'][m]:9.1f}" for m in rows_m)
            print(f"{mode:9} {f:8} {cells}  {d.mean():8.3f} / {d.max():5.2f}  {row['rows_independent']}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": out}, fh, indent=1)


if __name__ == "__main__":
    main()
