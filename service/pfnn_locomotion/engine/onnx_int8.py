"""int8 versions of the ONNX models (`onnx_export`): 8-bit weights, int8 arithmetic, rows never sharing a scale.

Three layer forms (`FORMS`), all quantizing each row's activations on its own, so a character's row never
depends on the other rows of the batch nor on their number (a plain `quantize_dynamic` model shares one
activation scale over the whole batch: measured 4.5 cm between a row alone and in a batch of 64):

* "blocks", constant models (one bin): one `com.microsoft.MatMulNBits` node per layer (bits 8,
  `accuracy_level` 4: onnxruntime quantizes each row's activations per block of `BLOCK` to int8), weights
  symmetric per block of `BLOCK` along the input axis, one float32 scale per block and output, default zero
  point 128. The cheapest form at batch 1 (one node per layer), but its M > 1 path costs about 25 us per
  extra row of one bin (8 rows 5x one row).
* "integer", the wide models (2 and 4 weight sets side by side): `_int_layer`, per-row dynamic
  quantization written in the graph feeding `MatMulIntegerToFloat` with one weight scale per output
  (`quantize_columns`), the blocks mixed by the row's coefficients times its step and the offsets and biases
  by one small product (`_int_layer`). The integer sums are exact and every float operation is elementwise, a
  min/max or a product over one row, so M = 1 equals M = 64 by construction. Layer 0: 0..255 between the row's
  min and max, uint8 x uint8, inputs scaled by `input_gain` first (folded into the normalisation); layers 1, 2:
  ELU outputs on 0..127 from -1 (`_shifted_elu`) x int8: neither can reach AVX2's int16 saturation of uint8 x
  int8 (`vpmaddubsw`). Its dozen small nodes per layer cost about 11 us at one bin's batch 1, which the wide
  models earn back and one bin does not.
* "vnni", the wide models where onnxruntime sums uint8 x int8 exactly (VNNI or AMX: `has_vnni`
  measures it; `mixed_form`): "integer" with every layer on 0..255 against int8 weights. VNNI's `vpdpbusd`
  sums uint8 x int8 in int32 (no saturation), while onnxruntime's uint8 x uint8 is the slow path there (a
  3-layer `MatMulInteger` chain at M = 8: 103 against 56 us); its AMX kernels are uint8 x int8 too. Measured
  on an AMD EPYC with AVX-512 VNNI (one thread, `Network.evaluate` with advancing phases, both forms
  interleaved in one process, median): cubic 0.95 / 0.89 / 0.82 of "integer" at 1 / 8 / 64 rows, linear 0.91
  / 0.94 / 0.93; one step against float32 (cm, mean / max) cubic 0.089 / 0.70 against 0.108 / 0.80, linear
  0.170 / 1.47 against 0.209 / 1.91. Where the products would saturate (AVX2) the models stay "integer".

The input normalisation is *not* folded into layer 0's weights: the raw inputs mix centimetres (hundreds)
with gait weights (0-1), and quantizing them per block lost the gaits (measured with the normalisation
folded: joint positions off by 5 cm max against float32 on random inputs, 1e6 with int8 activations). The
graph normalises `x` in float32 first (`Sub`, `Mul`), then the three quantized layers; the output scale
`Ystd` is folded into layer 2's weights and `Ymean` into its bias.

Measured (`benchmarks/bench_int8_forms.py`: onnxruntime 1.32, AVX2 without VNNI, 1 thread, best of
interleaved calls, load 4.5 on 2 cores; inputs Xmean + 0.5 Xstd noise), us per call at M = 1 / 8 / 64 rows,
joint positions against float32 mean / max cm:

| mode | form | M = 1 | M = 8 | M = 64 | mean / max |
| --- | --- | --- | --- | --- | --- |
| constant | float32 | 58 | 163 | 1168 | - |
| constant | blocks (used) | 44 | 221 | 1761 | 0.135 / 1.08 |
| constant | integer | 55 | 140 | 930 | 0.218 / 2.00 |
| linear | float32 | 123 | 439 | 2437 | - |
| linear | blocks (before) | 87 | 470 | 3456 | 0.118 / 1.00 |
| linear | integer (used) | 89 | 279 | 1768 | 0.209 / 1.91 |
| cubic | float32 | 453 | 979 | 5197 | - |
| cubic | blocks (before) | 253 | 940 | 8137 | 0.068 / 0.67 |
| cubic | integer (used) | 249 | 534 | 3092 | 0.108 / 0.80 |

On inputs recorded from walking scenes (cubic, one step): integer 0.039 cm mean, 0.64 max; blocks 0.022 /
0.75; integer without `input_gain` 0.204 / 3.1 (layer 0's per-row range is set by a few inputs), with 8-bit
hidden activations x uint8 weights 0.034 / 0.33 (cubic 64 rows about 15% slower). Other forms measured (one
bin): `MatMulNBits` block 128 1599 us at M = 64 (0.199 / 2.4 cm); bits 4 1287 us but 1.24 / 11 cm and rows
not independent; `accuracy_level` 1 979 us at M = 1; `MatMulInteger` uint8 x int8 with 8-bit activations
and weights 811 us at M = 64 but saturating (0.354 / 4.4 cm instead of 0.304); int8 x int8 934 us at M = 1
(no AVX2 kernel).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from . import layout

BITS = 8
BLOCK = 32  # weights per scale along the input axis (see the module docstring for 16)
ACCURACY_LEVEL = 4  # onnxruntime: int8 activations per block, integer dot products (VNNI / AMX)
MS_DOMAIN = "com.microsoft"
# MatMulNBits layers (`_qlayer`); per-row quantized MatMulInteger layers (`_int_layer`): "integer" safe on
# every x86 CPU, "vnni" (8-bit activations x int8 weights on every layer) exact only where `has_vnni`
FORMS = ("blocks", "integer", "vnni")
HIDDEN_LEVELS = 127  # "integer" layers 1, 2: activations on 0..127 (7 bits) x int8 weights: no saturation
PROBE_K, PROBE_N = 64, 16  # `has_vnni`'s product: 64 pairs of 255 x 127 per output


def matmul_integer_session(w: np.ndarray):
    """An onnxruntime session (one thread) of one `MatMulInteger`: uint8 `a [M, K]` times the int8 `w [K, N]` ->
    int32 `y [M, N]` (`has_vnni`'s probe; the tests check it against numpy on a layer-sized product)."""
    import onnxruntime as ort

    K, N = w.shape
    graph = helper.make_graph(
        [helper.make_node("MatMulInteger", ["a", "w"], ["y"])],
        "matmul_integer",
        [helper.make_tensor_value_info("a", TensorProto.UINT8, ["M", K])],
        [helper.make_tensor_value_info("y", TensorProto.INT32, ["M", N])],
        [numpy_helper.from_array(np.asarray(w, np.int8), "w")],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    return ort.InferenceSession(model.SerializeToString(), options, providers=["CPUExecutionProvider"])


@functools.lru_cache(maxsize=1)
def has_vnni() -> bool:
    """Whether onnxruntime's uint8 x int8 products sum exactly in int32 on this machine (VNNI's `vpdpbusd`, AMX),
    so 8-bit activations against int8 weights never saturate (AVX2's `vpmaddubsw` saturates pairs at int16).
    Measured, not read from the CPU's flags (it is what onnxruntime's kernels do that counts): one
    `MatMulInteger` of 255s by 127s at 1 and 8 rows, once per process (a few ms)."""
    sess = matmul_integer_session(np.full((PROBE_K, PROBE_N), 127, np.int8))
    exact = PROBE_K * 255 * 127
    return all(bool((sess.run(None, {"a": np.full((m, PROBE_K), 255, np.uint8)})[0] == exact).all()) for m in (1, 8))


def mixed_form() -> str:
    """The form of the int8 linear and cubic models on this CPU: "vnni" where it has VNNI (faster wide products:
    onnxruntime's uint8 x uint8 path there is emulated), else "integer"."""
    return "vnni" if has_vnni() else "integer"


def quantize_blocks(W: np.ndarray, block: int = BLOCK) -> tuple[np.ndarray, np.ndarray]:
    """`W [N, K]` float -> (`blob [N, ceil(K/block), block]` uint8 = q + 128, `scale [N * n_blocks]` float32),
    symmetric: `W ~= (blob - 128) * scale` per block, `|q| <= 127`, K zero-padded to whole blocks."""
    N, K = W.shape
    n_blocks = -(-K // block)
    Wp = np.pad(np.asarray(W, np.float64), ((0, 0), (0, n_blocks * block - K))).reshape(N, n_blocks, block)
    scale = np.abs(Wp).max(-1) / 127.0
    scale[scale == 0] = 1.0
    q = np.clip(np.round(Wp / scale[..., None]), -127, 127)
    return (q + 128).astype(np.uint8), scale.astype(np.float32).reshape(-1)


def dequantize_blocks(blob: np.ndarray, scale: np.ndarray, K: int) -> np.ndarray:
    """The float64 `[N, K]` weights an int8 layer holds (for tests and error bounds)."""
    N, n_blocks, block = blob.shape
    W = (blob.astype(np.float64) - 128.0) * scale.reshape(N, n_blocks, 1).astype(np.float64)
    return W.reshape(N, n_blocks * block)[:, :K]


def _f32(arr, name):
    return numpy_helper.from_array(np.ascontiguousarray(arr, dtype=np.float32), name)


def _qlayer(
    prev: str, W: np.ndarray, b: np.ndarray, k: int, out: str, coef: str | None = None, n: int = 1
) -> tuple[list, list]:
    """One `y = W h + b` layer, `W [n * N, K]`, as MatMulNBits: (nodes, initializers); with `coef` (`[B, n]`), the
    `n` weight sets' outputs mixed per row (`_mix`)."""
    NN, K = W.shape
    blob, scale = quantize_blocks(W)
    inits = [numpy_helper.from_array(blob, f"Wq{k}"), _f32(scale, f"Ws{k}"), _f32(b, f"b{k}")]
    node = helper.make_node(
        "MatMulNBits",
        [prev, f"Wq{k}", f"Ws{k}", "", "", f"b{k}"],
        [out if coef is None else f"l{k}_wide"],
        domain=MS_DOMAIN,
        K=K,
        N=NN,
        bits=BITS,
        block_size=BLOCK,
        accuracy_level=ACCURACY_LEVEL,
    )
    if coef is None:
        return [node], inits
    mix_nodes, mix_inits = _mix(f"l{k}_wide", coef, k, n, NN // n, out)
    return [node] + mix_nodes, inits + mix_inits


def _mix(wide: str, coef: str, k: int, n: int, N: int, out: str) -> tuple[list, list]:
    """`out [B, N] = sum_j coef[:, j] * wide[:, j*N:(j+1)*N]` (`wide [B, n * N]`, `coef [B, n]`): a batched `[1, n]
    x [n, N]` product per row, none of the `[B, n * N]` elementwise passes (nodes, initializers)."""
    p = f"l{k}_"
    inits = [
        numpy_helper.from_array(np.array([-1, n, N], np.int64), f"shape{k}"),
        numpy_helper.from_array(np.array([-1, N], np.int64), f"flat{k}"),
    ]
    nodes = [
        helper.make_node("Unsqueeze", [coef, "axis1"], [p + "coef3"]),
        helper.make_node("Reshape", [wide, f"shape{k}"], [p + "blocks"]),
        helper.make_node("MatMul", [p + "coef3", p + "blocks"], [p + "mixed3"]),
        helper.make_node("Reshape", [p + "mixed3", f"flat{k}"], [out]),
    ]
    return nodes, inits


def _normalise(Xmean: np.ndarray, Xstd: np.ndarray, gain: np.ndarray | None = None) -> tuple[list, list]:
    """`xn = (x - Xmean) / Xstd * gain` (`gain` per input, default 1: `input_gain`)."""
    nodes = [helper.make_node("Sub", ["x", "xmean"], ["xc"]), helper.make_node("Mul", ["xc", "xinv"], ["xn"])]
    inv = 1.0 / np.asarray(Xstd, np.float64) * (1.0 if gain is None else gain)
    return nodes, [_f32(Xmean, "xmean"), _f32(inv, "xinv")]


def input_gain(W0: np.ndarray) -> np.ndarray:
    """Per-input gains `g [K]` of layer 0 `W0 [N, K]` for per-row activation quantization: each input is
    scaled by its column's largest |weight| and the column divided by it (`W0 x = (W0 / g) (g x)`), so the
    inputs the layer weighs most get the finest steps of a row's range. Measured on one bin over recorded
    walking inputs (numpy): layer 0's quantization error 0.143 cm mean joint position without, 0.03 with
    (gain = colmax^0.5: 0.05)."""
    g = np.abs(np.asarray(W0, np.float64)).max(0)
    g[g == 0] = 1.0
    return g


def _model(nodes, inputs, inits, name) -> onnx.ModelProto:
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, ["B", layout.Y_DIM])
    graph = helper.make_graph(nodes, name, inputs, [y], initializer=inits)
    opsets = [helper.make_opsetid("", 17), helper.make_opsetid(MS_DOMAIN, 1)]
    model = helper.make_model(graph, opset_imports=opsets, producer_name="pfnn-locomotion")
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model


def fold_output(layers: list, Ystd: np.ndarray, Ymean: np.ndarray) -> list:
    """Fold `y * Ystd + Ymean` into the last layer of `[(W [..., out, in], b [..., out]) x 3]` (float64)."""
    (W0, b0), (W1, b1), (W2, b2) = layers
    ys = np.asarray(Ystd, np.float64)
    return [(W0, b0), (W1, b1), (W2 * ys[:, None], b2 * ys + np.asarray(Ymean, np.float64))]


def _prologue(layers: list, Xmean, Xstd, form: str) -> tuple[list, list, list, Callable, Callable]:
    """(layers, nodes, initializers, the layer builder, the hidden activation) before the first layer: the
    normalisation, and for the integer forms layer 0's `input_gain` folded into it and the shared constants.
    MatMulNBits layers read the ELU itself, integer layers its shifted form (`_shifted_elu`)."""
    if form not in FORMS:
        raise ValueError(f"form: unknown {form!r}; use one of {FORMS}")
    if form == "blocks":
        return layers, *_normalise(Xmean, Xstd), _qlayer, _elu
    W0, b0 = layers[0]
    gain = input_gain(W0.reshape(-1, W0.shape[-1]))
    nodes, inits = _normalise(Xmean, Xstd, gain)
    layer = functools.partial(_int_layer, vnni=form == "vnni")
    return [(W0 / gain, b0)] + list(layers[1:]), nodes, inits + _row_constants(), layer, _shifted_elu


def _elu(z: str, out: str) -> list:
    return [helper.make_node("Elu", [z], [out], alpha=1.0)]


def _build(layers: list, Xmean, Xstd, form: str, name: str, coef: str | None = None, n: int = 1) -> onnx.ModelProto:
    """The model of `layers` ([(W [n * out, in], b [n * out]) x 3], output normalisation folded) in `form`: the
    normalisation, the three layers with the form's activation between them, and with `coef` (`[B, n]`) each
    layer's `n` weight sets mixed per row."""
    layers, nodes, inits, layer, activation = _prologue(layers, Xmean, Xstd, form)
    inputs = [helper.make_tensor_value_info("x", TensorProto.FLOAT, ["B", layout.X_DIM])]
    if coef is not None:
        inputs.append(helper.make_tensor_value_info(coef, TensorProto.FLOAT, ["B", n]))
        inits.append(numpy_helper.from_array(np.array([1], np.int64), "axis1"))
    prev = "xn"
    for k, (W, b) in enumerate(layers):
        out = "y" if k == 2 else f"z{k}"
        lnodes, linits = layer(prev, W, b, k, out) if coef is None else layer(prev, W, b, k, out, coef=coef, n=n)
        nodes, inits = nodes + lnodes, inits + linits
        if k < 2:
            nodes += activation(out, f"h{k}")
            prev = f"h{k}"
    return _model(nodes, inputs, inits, name)


def _shifted_elu(z: str, out: str) -> list:
    """`out = ELU(z) + 1 = max(z + 1, exp(min(z, 0)))` (>= 0: the next integer layer's activations less their
    floor of -1; `exp(x) >= 1 + x`, so the max picks `z + 1` where `z > 0`): four elementwise nodes, measured
    cheaper than onnxruntime's `Elu` and the `Add` after it (onnxruntime's profile, 64 rows of the cubic model:
    `Elu` 185 us a layer, the four nodes together under 40)."""
    return [
        helper.make_node("Min", [z, "zero"], [z + "_neg"]),
        helper.make_node("Exp", [z + "_neg"], [z + "_exp"]),
        helper.make_node("Add", [z, "one"], [z + "_up"]),
        helper.make_node("Max", [z + "_up", z + "_exp"], [out]),
    ]


def constant_model(layers: list, Xmean, Xstd, name: str, form: str = "blocks") -> onnx.ModelProto:
    """One bin, int8: `layers` = [(W [out, in], b [out]) x 3] with only the output normalisation folded;
    `form` one of FORMS (the models use "blocks"; `benchmarks/bench_int8_forms.py` compares them)."""
    return _build(layers, Xmean, Xstd, form, name)


def quantize_columns(W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`W [N, K]` float -> (`q [N, K]` float64 integers, `|q| <= 127`, `scale [N]` float64), symmetric per output:
    `W ~= q * scale[:, None]` (the `MatMulInteger` layers' weights)."""
    W = np.asarray(W, np.float64)
    scale = np.abs(W).max(1) / 127.0
    scale[scale == 0] = 1.0
    return np.clip(np.round(W / scale[:, None]), -127, 127), scale


def _row_constants() -> list:
    """Scalars the per-row activation quantization of `_int_layer` and `_shifted_elu` share."""
    return [
        _f32(np.array(255.0), "q255"),
        _f32(np.array(1.0 / 255.0), "inv255"),
        _f32(np.array(float(HIDDEN_LEVELS)), "qhidden"),
        _f32(np.array(1.0 / HIDDEN_LEVELS), "invhidden"),
        _f32(np.array(1e-30), "tiny"),
        _f32(np.array(0.0), "zero"),
        _f32(np.array(1.0), "one"),
        _f32(np.array(2.0**-23), "span_floor"),  # a row of ELU outputs all at -1 still spans 2^-23
    ]


def _int_layer(
    prev: str, W: np.ndarray, b: np.ndarray, k: int, out: str, vnni: bool = False, coef: str | None = None, n: int = 1
) -> tuple[list, list]:
    """One `y = W h + b` layer, `W [n * N, K]`, with per-row dynamic activation quantization written in the graph
    and exact integer products: (nodes, initializers). With `coef` (`[B, n]`), `n` weight sets side by side
    (block-major rows, `b [n * N]`) mixed per row: `out [B, N] = sum_j coef[:, j] * (W_j h + b_j)`.

    Layer 0 maps each row's activations onto 0..255 between its own `lo` and `hi` (`ReduceMin`/`ReduceMax` over
    the row), `q = Round((h - lo) * 255 / (hi - lo))` as uint8. Layers 1 and 2 read shifted ELU outputs `h + 1
    >= 0` (`_shifted_elu`: `lo = -1`, its term folded into the bias). Weights have one scale per output
    (`quantize_columns`).
    - "integer" (`vnni` False, safe on every x86 CPU): layer 0 against uint8 weights with zero point 128, layers
      1 and 2 on 0..127 (`HIDDEN_LEVELS`) against int8 weights, so no product can reach AVX2's int16 saturation
      of uint8 x int8 (`vpmaddubsw`: 2 x 127 x 127 < 32767; 255 x 127 pairs saturate).
    - "vnni" (`vnni` True): every layer on 0..255 against int8 weights: with VNNI (`vpdpbusd`) the products sum
      in int32 directly, and onnxruntime's uint8 x uint8 path there is the slow one.
    `MatMulIntegerToFloat` gives `(q . Wq) * scale` (the int32 sum is exact). One set: `* row step + lo * colsum +
    b`. Mixed: the row's step folded into its coefficients first (`[B, n]`), the blocks summed by a batched
    `[1, n] x [n, N]` product per row, and the offsets and biases mixed by one `[B, n] x [n, N]` product (`[B,
    2n]` with layer 0's `lo`): none of the `[B, n * N]` elementwise passes (64 rows of the cubic model: 1186
    against 1522 us a call with the ELUs, measured interleaved). Every float operation is elementwise, a max/min
    over one row or a product of one row: a row's bits never depend on the other rows nor on their number."""
    q, scale = quantize_columns(W)
    colsum = scale * q.sum(1)  # sum_k W~[n, k]: the product of a row of `lo`s
    p = f"l{k}_"
    inits = [_f32(scale, f"Ws{k}")]
    if k == 0 and not vnni:
        weights = [f"Wq{k}", "one", f"Ws{k}", "", f"Wz{k}"]
        inits += [
            numpy_helper.from_array((q.T + 128).astype(np.uint8), f"Wq{k}"),
            numpy_helper.from_array(np.array(128, np.uint8), f"Wz{k}"),
        ]
    else:
        weights = [f"Wq{k}", "one", f"Ws{k}"]
        inits.append(numpy_helper.from_array(q.T.astype(np.int8), f"Wq{k}"))
    if k == 0:
        nodes = [
            helper.make_node("ReduceMin", [prev], [p + "lo"], axes=[1], keepdims=1),
            helper.make_node("ReduceMax", [prev], [p + "hi"], axes=[1], keepdims=1),
            helper.make_node("Sub", [p + "hi", p + "lo"], [p + "span0"]),
            helper.make_node("Max", [p + "span0", "tiny"], [p + "span"]),
            helper.make_node("Sub", [prev, p + "lo"], [p + "shifted"]),
        ]
        shifted = p + "shifted"
    else:
        nodes = [
            helper.make_node("ReduceMax", [prev], [p + "hi"], axes=[1], keepdims=1),
            helper.make_node("Max", [p + "hi", "span_floor"], [p + "span"]),
        ]
        shifted = prev
    levels, inv_levels = ("q255", "inv255") if k == 0 or vnni else ("qhidden", "invhidden")
    nodes += [
        helper.make_node("Div", [levels, p + "span"], [p + "inv"]),
        helper.make_node("Mul", [p + "span", inv_levels], [p + "step"]),
        helper.make_node("Mul", [shifted, p + "inv"], [p + "scaled"]),
        helper.make_node("Round", [p + "scaled"], [p + "rounded"]),
        helper.make_node("Cast", [p + "rounded"], [p + "q"], to=TensorProto.UINT8),
        helper.make_node("MatMulIntegerToFloat", [p + "q", *weights], [p + "prod"], domain=MS_DOMAIN),
    ]
    bias = np.asarray(b, np.float64) - (0.0 if k == 0 else colsum)  # layers 1, 2: + lo * colsum, lo = -1
    if coef is None:
        nodes.append(helper.make_node("Mul", [p + "prod", p + "step"], [p + "stepped"]))
        z = p + "stepped"
        if k == 0:
            inits.append(_f32(colsum, f"Wc{k}"))
            nodes += [
                helper.make_node("Mul", [p + "lo", f"Wc{k}"], [p + "offset"]),
                helper.make_node("Add", [p + "stepped", p + "offset"], [p + "z"]),
            ]
            z = p + "z"
        inits.append(_f32(bias, f"b{k}"))
        return nodes + [helper.make_node("Add", [z, f"b{k}"], [out])], inits
    N = len(bias) // n
    nodes.append(helper.make_node("Mul", [coef, p + "step"], [p + "cs"]))
    mix_nodes, mix_inits = _mix(p + "prod", p + "cs", k, n, N, p + "mixed")
    nodes, inits = nodes + mix_nodes, inits + mix_inits
    if k == 0:
        inits.append(_f32(np.concatenate([colsum.reshape(n, N), bias.reshape(n, N)]), f"b{k}"))
        nodes += [
            helper.make_node("Mul", [coef, p + "lo"], [p + "clo"]),
            helper.make_node("Concat", [p + "clo", coef], [p + "cc"], axis=1),
            helper.make_node("MatMul", [p + "cc", f"b{k}"], [p + "offset"]),
        ]
    else:
        inits.append(_f32(bias.reshape(n, N), f"b{k}"))
        nodes.append(helper.make_node("MatMul", [coef, f"b{k}"], [p + "offset"]))
    return nodes + [helper.make_node("Add", [p + "mixed", p + "offset"], [out])], inits


def mixed_model(
    layers: list, Xmean, Xstd, n_points: int, coef_name: str, name: str, form: str | None = None
) -> onnx.ModelProto:
    """`n_points` weight sets side by side (`[n*out, in]`, block-major rows), mixed per row by
    `coef[B, n_points]`; `layers` = [(W [n, out, in], b [n, out]) x 3], output normalisation folded; `form` one
    of FORMS (default `mixed_form()`, as the models)."""
    flat = [(W.reshape(-1, W.shape[-1]), b.reshape(-1)) for W, b in layers]
    return _build(flat, Xmean, Xstd, form or mixed_form(), name, coef_name, n_points)
