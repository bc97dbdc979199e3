"""int8 versions of the ONNX models (`onnx_export`): weights in blocks of 8-bit integers, int8 arithmetic.

Each layer is one `com.microsoft.MatMulNBits` node (bits 8, `accuracy_level` 4: onnxruntime quantizes each
row's activations per block of `BLOCK` to int8 and multiplies with VNNI), so a character's row never depends
on the other rows of the batch (a plain `quantize_dynamic` model shares one activation scale over the whole
batch: measured 4.5 cm between a row alone and in a batch of 64). Weights are symmetric per block of `BLOCK`
along the input axis, one float32 scale per block and output, stored with the default zero point 128.

The input normalisation is *not* folded into layer 0 here: the raw inputs mix centimetres (hundreds) with
gait weights (0-1), and quantizing them per block lost the gaits (measured with the normalisation folded:
joint positions off by 5 cm max against float32 on random inputs, 1e6 with int8 activations). The graph
normalises `x` in float32 first (`Sub`, `Mul`), then the three quantized layers; the output scale `Ystd`
is folded into layer 2's weights and `Ymean` into its bias.

Measured on one bin (onnxruntime 1.32, 1 thread, batch 1, inputs Xmean + 0.5 Xstd noise): 0.69 MB instead
of 2.39, 26 us instead of 88; joint positions against float32 mean 0.14 cm, max 1.8 cm (block 16: 0.11 /
1.3 cm at 32 us; weights only, `accuracy_level` 0: 0.08 / 1.1 cm but 770 us, the un-vectorised path).
"""

from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from . import layout

BITS = 8
BLOCK = 32  # weights per scale along the input axis (see the module docstring for 16)
ACCURACY_LEVEL = 4  # onnxruntime: int8 activations per block, integer dot products (VNNI / AMX)
MS_DOMAIN = "com.microsoft"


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


def _qlayer(prev: str, W: np.ndarray, b: np.ndarray, k: int, out: str) -> tuple[list, list]:
    """One `y = W h + b` layer, `W [N, K]`, as MatMulNBits: (nodes, initializers)."""
    N, K = W.shape
    blob, scale = quantize_blocks(W)
    inits = [numpy_helper.from_array(blob, f"Wq{k}"), _f32(scale, f"Ws{k}"), _f32(b, f"b{k}")]
    node = helper.make_node(
        "MatMulNBits",
        [prev, f"Wq{k}", f"Ws{k}", "", "", f"b{k}"],
        [out],
        domain=MS_DOMAIN,
        K=K,
        N=N,
        bits=BITS,
        block_size=BLOCK,
        accuracy_level=ACCURACY_LEVEL,
    )
    return [node], inits


def _normalise(Xmean: np.ndarray, Xstd: np.ndarray) -> tuple[list, list]:
    nodes = [helper.make_node("Sub", ["x", "xmean"], ["xc"]), helper.make_node("Mul", ["xc", "xinv"], ["xn"])]
    return nodes, [_f32(Xmean, "xmean"), _f32(1.0 / np.asarray(Xstd, np.float64), "xinv")]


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


def constant_model(layers: list, Xmean, Xstd, name: str) -> onnx.ModelProto:
    """One bin, int8: `layers` = [(W [out, in], b [out]) x 3] with only the output normalisation folded."""
    nodes, inits = _normalise(Xmean, Xstd)
    prev = "xn"
    for k, (W, b) in enumerate(layers):
        out = "y" if k == 2 else f"z{k}"
        n, i = _qlayer(prev, W, b, k, out)
        nodes, inits = nodes + n, inits + i
        if k < 2:
            nodes.append(helper.make_node("Elu", [out], [f"h{k}"], alpha=1.0))
            prev = f"h{k}"
    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, ["B", layout.X_DIM])
    return _model(nodes, [x], inits, name)


def quantize_columns(W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`W [N, K]` float -> (`q [N, K]` float64 integers, `|q| <= 127`, `scale [N]` float64), symmetric per output:
    `W ~= q * scale[:, None]` (the `MatMulInteger` layers' weights)."""
    W = np.asarray(W, np.float64)
    scale = np.abs(W).max(1) / 127.0
    scale[scale == 0] = 1.0
    return np.clip(np.round(W / scale[:, None]), -127, 127), scale


def _row_constants() -> list:
    """Scalars the per-row activation quantization of `_int_layer` shares."""
    return [
        _f32(np.array(255.0), "q255"),
        _f32(np.array(1.0 / 255.0), "inv255"),
        _f32(np.array(1e-30), "tiny"),
        _f32(np.array(1.0), "one"),
        _f32(np.array(-1.0 + 2.0**-23), "elu_floor"),  # hi + 1 >= 2^-23 > 0
    ]


def _int_layer(prev: str, W: np.ndarray, b: np.ndarray, k: int, out: str) -> tuple[list, list]:
    """One `y = W h + b` layer, `W [N, K]`, with per-row dynamic activation quantization written in the graph and
    exact integer products: (nodes, initializers).

    Each row's activations are mapped onto 0..255 between its own `lo` and `hi` (`ReduceMin`/`ReduceMax` over
    the row; layers 1 and 2 read ELU outputs, `>= -1`, so `lo = -1` there and its term is folded into the bias),
    `q = Round((h - lo) * 255 / (hi - lo))` cast to uint8; weights are uint8 with zero point 128, one scale per
    output (`quantize_columns`). `MatMulIntegerToFloat` gives `(q . (Wq - 128)) * scale` (the int32 sum is
    exact; uint8 x uint8 so AVX2's `vpmaddubsw` int16 saturation of uint8 x int8 cannot occur), then `* row
    step + lo * colsum + b`. Every float operation is elementwise or a max/min over one row: a row's bits never
    depend on the other rows nor their number."""
    q, scale = quantize_columns(W)
    colsum = scale * q.sum(1)  # sum_k W~[n, k]: the product of a row of `lo`s
    p = f"l{k}_"
    inits = [
        numpy_helper.from_array((q.T + 128).astype(np.uint8), f"Wq{k}"),
        numpy_helper.from_array(np.array(128, np.uint8), f"Wz{k}"),
        _f32(scale, f"Ws{k}"),
    ]
    if k == 0:
        inits += [_f32(colsum, f"Wc{k}"), _f32(b, f"b{k}")]
        nodes = [
            helper.make_node("ReduceMin", [prev], [p + "lo"], axes=[1], keepdims=1),
            helper.make_node("ReduceMax", [prev], [p + "hi"], axes=[1], keepdims=1),
            helper.make_node("Sub", [p + "hi", p + "lo"], [p + "span0"]),
            helper.make_node("Max", [p + "span0", "tiny"], [p + "span"]),
            helper.make_node("Sub", [prev, p + "lo"], [p + "shifted"]),
        ]
    else:
        inits.append(_f32(np.asarray(b, np.float64) - colsum, f"b{k}"))  # lo = -1
        nodes = [
            helper.make_node("ReduceMax", [prev], [p + "hi0"], axes=[1], keepdims=1),
            helper.make_node("Max", [p + "hi0", "elu_floor"], [p + "hi"]),
            helper.make_node("Add", [p + "hi", "one"], [p + "span"]),
            helper.make_node("Add", [prev, "one"], [p + "shifted"]),
        ]
    nodes += [
        helper.make_node("Div", ["q255", p + "span"], [p + "inv"]),
        helper.make_node("Mul", [p + "span", "inv255"], [p + "step"]),
        helper.make_node("Mul", [p + "shifted", p + "inv"], [p + "scaled"]),
        helper.make_node("Round", [p + "scaled"], [p + "rounded"]),
        helper.make_node("Cast", [p + "rounded"], [p + "q"], to=TensorProto.UINT8),
        helper.make_node(
            "MatMulIntegerToFloat",
            [p + "q", f"Wq{k}", "one", f"Ws{k}", "", f"Wz{k}"],
            [p + "prod"],
            domain=MS_DOMAIN,
        ),
        helper.make_node("Mul", [p + "prod", p + "step"], [p + "stepped" if k == 0 else p + "z"]),
    ]
    if k == 0:
        nodes += [
            helper.make_node("Mul", [p + "lo", f"Wc{k}"], [p + "offset"]),
            helper.make_node("Add", [p + "stepped", p + "offset"], [p + "z"]),
        ]
    nodes.append(helper.make_node("Add", [p + "z", f"b{k}"], [out]))
    return nodes, inits


def mixed_model(layers: list, Xmean, Xstd, n_points: int, coef_name: str, name: str) -> onnx.ModelProto:
    """`n_points` weight sets side by side (`[n*out, in]`, block-major rows), mixed per row by
    `coef[B, n_points]`; `layers` = [(W [n, out, in], b [n, out]) x 3], output normalisation folded."""
    coef = helper.make_tensor_value_info(coef_name, TensorProto.FLOAT, ["B", n_points])
    nodes, inits = _normalise(Xmean, Xstd)
    inits += _row_constants()
    nodes.append(helper.make_node("Unsqueeze", [coef_name, "axis2"], ["coef3"]))
    inits += [numpy_helper.from_array(np.array([2], np.int64), "axis2")]
    inits += [numpy_helper.from_array(np.array([1], np.int64), "axis1")]
    prev = "xn"
    for k, (W, b) in enumerate(layers):
        n, out_dim, in_dim = W.shape
        qn, qi = _int_layer(prev, W.reshape(n * out_dim, in_dim), b.reshape(n * out_dim), k, f"wide{k}")
        nodes, inits = nodes + qn, inits + qi
        inits.append(numpy_helper.from_array(np.array([-1, n, out_dim], np.int64), f"shape{k}"))
        out = "y" if k == 2 else f"z{k}"
        nodes += [
            helper.make_node("Reshape", [f"wide{k}", f"shape{k}"], [f"blocks{k}"]),
            helper.make_node("Mul", [f"blocks{k}", "coef3"], [f"weighted{k}"]),
            helper.make_node("ReduceSum", [f"weighted{k}", "axis1"], [out], keepdims=0),
        ]
        if k < 2:
            nodes.append(helper.make_node("Elu", [out], [f"h{k}"], alpha=1.0))
            prev = f"h{k}"
    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, ["B", layout.X_DIM])
    return _model(nodes, [x, coef], inits, name)
