"""Export the PFNN to ONNX models (opset 17), normalisation folded into the first and last layers.

Three model families, all with a dynamic batch axis `B`:

* constant: one model per phase bin, `x[B,342] -> y[B,311]` (50 files).
* linear: one model per pair of neighbouring bins of the 10-bin set (bins 0, 5, ..., 45), inputs
  `x[B,342]` and `mix[B,1]`; every layer is `(1-mix) * (W_a h + b_a) + mix * (W_b h + b_b)`, which equals
  the reference runtime's interpolated weights because each layer is linear in its weights (10 files).
* cubic: one model holding the 4 Catmull-Rom control points side by side, inputs `x[B,342]` and
  `coef[B,4]` (spline coefficients of each row's phase); each layer is one `[in, 4*out]` product, then a
  per-row weighted sum over the 4 blocks: the exact spline at any mix of phases in one call (1 file).

int8 versions of all three (`onnx_int8`, `PRECISIONS`) sit beside them with an `int8_` prefix (`int8_vnni_` for
the linear and cubic ones of a CPU with VNNI: `onnx_int8.mixed_form`).

`export.json` records the sha256 of every model written; `verified_models` reads each cached model once,
checks it against that record and re-exports a missing, modified or unrecorded one (a cache is
user-writable: a model swapped there would otherwise run as the network), then fails with
`OnnxCacheError` if the fresh export does not verify either.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from . import layout, onnx_int8
from . import weights as weights_mod

OPSET = 17
# 2: int8 linear and cubic models are MatMulInteger layers (onnx_int8._int_layer); 3: their blocks mixed by
# products and their ELUs shifted (`onnx_int8._int_layer`, `_shifted_elu`)
FORMAT_VERSION = 3
LINEAR_BINS = list(range(0, weights_mod.N_BINS, 5))
MODES = ("constant", "linear", "cubic")
PRECISIONS = ("fp32", "int8")  # float32 (the release's own numbers) and onnx_int8's blocked int8
EXPORT_JSON = "export.json"


class OnnxCacheError(RuntimeError):
    """A cached model does not match the hash recorded when it was exported, even after exporting again."""


def fold_normalisation(layers: list, Xmean: np.ndarray, Xstd: np.ndarray, Ymean: np.ndarray, Ystd: np.ndarray) -> list:
    """Fold `(x - Xmean)/Xstd` into layer 0 and `y*Ystd + Ymean` into layer 2 (float64 in, float64 out).

    `layers` is `[(W [..., out, in], b [..., out]) x 3]`; returns the same structure.
    """
    (W0, b0), (W1, b1), (W2, b2) = layers
    inv = 1.0 / Xstd.astype(np.float64)
    W0f = W0 * inv
    b0f = b0 - np.einsum("...oi,i->...o", W0f, Xmean.astype(np.float64))
    W2f = W2 * Ystd.astype(np.float64)[:, None]
    b2f = b2 * Ystd.astype(np.float64) + Ymean.astype(np.float64)
    return [(W0f, b0f), (W1, b1), (W2f, b2f)]


def _init(name, arr):
    return numpy_helper.from_array(np.ascontiguousarray(arr, dtype=np.float32), name)


def _model(nodes, inputs, inits, name):
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, ["B", layout.Y_DIM])
    graph = helper.make_graph(nodes, name, inputs, [y], initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="pfnn-locomotion")
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model


def _x_input():
    return helper.make_tensor_value_info("x", TensorProto.FLOAT, ["B", layout.X_DIM])


def constant_model(layers: list, name: str) -> onnx.ModelProto:
    """One bin: three Gemm layers with ELU between. `layers` = folded [(W [out,in], b [out]) x 3]."""
    nodes, inits, prev = [], [], "x"
    for k, (W, b) in enumerate(layers):
        inits += [_init(f"W{k}", W.T), _init(f"b{k}", b)]
        out = "y" if k == 2 else f"z{k}"
        nodes.append(helper.make_node("Gemm", [prev, f"W{k}", f"b{k}"], [out]))
        if k < 2:
            nodes.append(helper.make_node("Elu", [out], [f"h{k}"], alpha=1.0))
            prev = f"h{k}"
    return _model(nodes, [_x_input()], inits, name)


def mixed_model(layers: list, n_points: int, coef_name: str, name: str) -> onnx.ModelProto:
    """`n_points` weight sets side by side, mixed per row by `coef[B, n_points]`.

    `layers` = folded [(W [n, out, in], b [n, out]) x 3].
    """
    coef = helper.make_tensor_value_info(coef_name, TensorProto.FLOAT, ["B", n_points])
    nodes, inits, prev = [], [], "x"
    nodes.append(helper.make_node("Unsqueeze", [coef_name, "axis2"], ["coef3"]))
    inits.append(numpy_helper.from_array(np.array([2], np.int64), "axis2"))
    inits.append(numpy_helper.from_array(np.array([1], np.int64), "axis1"))
    for k, (W, b) in enumerate(layers):
        n, out_dim, in_dim = W.shape
        wide = np.transpose(W, (2, 0, 1)).reshape(in_dim, n * out_dim)  # [in, n*out], block-major columns
        inits += [
            _init(f"W{k}", wide),
            _init(f"b{k}", b.reshape(n * out_dim)),
            numpy_helper.from_array(np.array([-1, n, out_dim], np.int64), f"shape{k}"),
        ]
        nodes += [
            helper.make_node("Gemm", [prev, f"W{k}", f"b{k}"], [f"wide{k}"]),
            helper.make_node("Reshape", [f"wide{k}", f"shape{k}"], [f"blocks{k}"]),
            helper.make_node("Mul", [f"blocks{k}", "coef3"], [f"weighted{k}"]),
        ]
        out = "y" if k == 2 else f"z{k}"
        nodes.append(helper.make_node("ReduceSum", [f"weighted{k}", "axis1"], [out], keepdims=0))
        if k < 2:
            nodes.append(helper.make_node("Elu", [out], [f"h{k}"], alpha=1.0))
            prev = f"h{k}"
    return _model(nodes, [_x_input(), coef], inits, name)


def onnx_cache_dir(w: weights_mod.PFNNWeights) -> Path:
    """The cache directory of these weights' models (keyed by format version and weights hash)."""
    return weights_mod.cache_dir() / "onnx" / f"v{FORMAT_VERSION}-{w.sha256[:16]}"


def check_precision(precision: str) -> str:
    """`precision` if it is one of PRECISIONS, else ValueError."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision: unknown {precision!r}; use one of {PRECISIONS}")
    return precision


def model_paths(out_dir: Path, precision: str = "fp32") -> dict[str, list[Path]]:
    """Model files per mode in `out_dir`: 50 constant (by bin), 10 linear (by LINEAR_BINS pair), 1 cubic;
    float32 names unprefixed, the others prefixed by their precision (`int8_constant_000.onnx`), the int8
    linear and cubic ones also by their form where it is not "integer" (`onnx_int8.mixed_form`:
    `int8_vnni_cubic.onnx`)."""
    pre = "" if check_precision(precision) == "fp32" else f"{precision}_"
    form = onnx_int8.mixed_form() if precision == "int8" else "integer"
    mixed = pre if form == "integer" else f"{pre}{form}_"
    return {
        "constant": [out_dir / f"{pre}constant_{i:03d}.onnx" for i in range(weights_mod.N_BINS)],
        "linear": [out_dir / f"{mixed}linear_{i:02d}.onnx" for i in range(len(LINEAR_BINS))],
        "cubic": [out_dir / f"{mixed}cubic.onnx"],
    }


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def read_export(out_dir: Path) -> dict:
    """`export.json` of `out_dir` ({} when absent or unreadable)."""
    try:
        record = json.loads((out_dir / EXPORT_JSON).read_text())
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


def _jobs(w: weights_mod.PFNNWeights, paths: dict[str, list[Path]], precision: str, cp) -> list:
    """(file, build its model) for every model of `paths`; each job builds its model when it runs (one model
    in memory at a time)."""
    raw = [(W.astype(np.float64), b.astype(np.float64)) for W, b in w.layers()]
    if precision == "int8":
        bins = onnx_int8.fold_output(raw, w.Ystd, w.Ymean)
        cubic_layers = onnx_int8.fold_output(cp.layers, w.Ystd, w.Ymean)
        xn = (w.Xmean, w.Xstd)

        def constant(i):
            return onnx_int8.constant_model([(W[i], b[i]) for W, b in bins], *xn, f"pfnn_int8_constant_{i:03d}")

        def mixed(layers, n, coef, name):
            return onnx_int8.mixed_model(layers, *xn, n, coef, name)  # this CPU's form, as model_paths names it
    else:
        norm = (w.Xmean, w.Xstd, w.Ymean, w.Ystd)
        bins = fold_normalisation(raw, *norm)
        cubic_layers = fold_normalisation(cp.layers, *norm)

        def constant(i):
            return constant_model([(W[i], b[i]) for W, b in bins], f"pfnn_constant_{i:03d}")

        def mixed(layers, n, coef, name):
            return mixed_model(layers, n, coef, name)

    tag = "" if precision == "fp32" else f"{precision}_"

    def linear(j: int) -> Callable[[], onnx.ModelProto]:
        a, c = LINEAR_BINS[j], LINEAR_BINS[(j + 1) % len(LINEAR_BINS)]
        return lambda: mixed([(W[[a, c]], b[[a, c]]) for W, b in bins], 2, "mix2", f"pfnn_{tag}linear_{j:02d}")

    jobs: list[tuple[Path, Callable[[], onnx.ModelProto]]] = []
    jobs += [(p, functools.partial(constant, i)) for i, p in enumerate(paths["constant"])]
    jobs += [(p, linear(j)) for j, p in enumerate(paths["linear"])]
    jobs.append((paths["cubic"][0], lambda: mixed(cubic_layers, 4, "coef", f"pfnn_{tag}cubic")))
    return jobs


def export_all(
    w: weights_mod.PFNNWeights,
    out_dir: Path,
    progress=None,
    modes: tuple[str, ...] = MODES,
    precision: str = "fp32",
) -> dict[str, list[Path]]:
    """Write the models of `modes` (default: all) at `precision` into `out_dir` (atomically, file by file)
    plus an `export.json` description with the sha256 of each model (kept for the models of other modes and
    precisions)."""
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        raise ValueError(f"modes: unknown {unknown}; use some of {MODES}")
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = model_paths(out_dir, precision)
    X = f"x[B,{layout.X_DIM}]"
    cp = weights_mod.recover_control_points(w)
    jobs = _jobs(w, paths, precision, cp)
    wanted = {p for m in modes for p in paths[m]}
    jobs = [(p, make) for p, make in jobs if p in wanted]
    previous = read_export(out_dir)
    hashes = dict(previous.get("sha256") or {}) if previous.get("weights_sha256") == w.sha256 else {}
    for n, (p, make) in enumerate(jobs):
        data = make().SerializeToString()
        tmp = p.with_suffix(".tmp")
        tmp.write_bytes(data)
        os.replace(tmp, p)
        hashes[p.name] = _sha256(data)
        if progress:
            progress(n + 1, len(jobs), p.name)
    tmp_json = out_dir / (EXPORT_JSON + ".tmp")
    tmp_json.write_text(
        json.dumps(
            {
                "format_version": FORMAT_VERSION,
                "opset": OPSET,
                "weights_sha256": w.sha256,
                "control_point_reconstruction_error": cp.max_abs_error,
                "linear_bins": LINEAR_BINS,
                "inputs": {"constant": [X], "linear": [X, "mix2[B,2]"], "cubic": [X, "coef[B,4]"]},
                "sha256": dict(sorted(hashes.items())),
            },
            indent=1,
        )
    )
    os.replace(tmp_json, out_dir / EXPORT_JSON)
    return paths


def _read_verified(
    out_dir: Path, modes: tuple[str, ...], precision: str = "fp32"
) -> tuple[dict[str, list[bytes]], list[str]]:
    """The bytes of each model of `modes` at `precision`, and the names that are missing or do not match
    `export.json`."""
    recorded = read_export(out_dir).get("sha256") or {}
    models: dict[str, list[bytes]] = {}
    bad = []
    for mode in modes:
        models[mode] = []
        for p in model_paths(out_dir, precision)[mode]:
            try:
                data = p.read_bytes()
            except OSError:
                data = b""
            if not data or recorded.get(p.name) != _sha256(data):
                bad.append(p.name)
            models[mode].append(data)
    return models, bad


def verified_models(
    w: weights_mod.PFNNWeights, modes=MODES, progress=None, precision: str = "fp32"
) -> dict[str, list[bytes]]:
    """The serialized models of `modes` at `precision` from the cache keyed by the weights' hash, each checked
    against the sha256 recorded at export. Exports on first use; re-exports the modes of a missing, modified or
    unrecorded model; OnnxCacheError if they still do not match."""
    modes = tuple(modes)
    out_dir = onnx_cache_dir(w)
    record = read_export(out_dir)
    if record and record.get("weights_sha256") not in (None, w.sha256):
        raise OnnxCacheError(f"{out_dir / EXPORT_JSON} is for weights {record['weights_sha256'][:16]}, not these")
    models, bad = _read_verified(out_dir, modes, precision)
    if bad:
        stale = tuple(m for m in modes if any(p.name in bad for p in model_paths(out_dir, precision)[m]))
        export_all(w, out_dir, progress, stale, precision)
        models, bad = _read_verified(out_dir, modes, precision)
        if bad:
            raise OnnxCacheError(
                f"{out_dir}: {', '.join(bad[:3])} do not match the sha256 recorded in {EXPORT_JSON} right after "
                f"exporting them; is something else writing there? Delete the folder (or set PFNN_CACHE) and retry"
            )
    return models


def ensure_exported(w: weights_mod.PFNNWeights, progress=None, modes=MODES, precision: str = "fp32") -> Path:
    """Export (or repair) the cached models of `modes` at `precision`, verified against their recorded hashes;
    return the directory."""
    verified_models(w, modes, progress, precision)
    return onnx_cache_dir(w)
