"""Each reduced precision against float32: one network step on inputs around the training mean, and whole
animations (joint positions of the demo scene's characters), within the bounds measured for int8; int8 rows
are independent of the rest of the batch (per-row activation quantization), and the models are cached and
verified like the float32 ones."""

from __future__ import annotations

import numpy as np
import pytest

from pfnn_locomotion.engine import layout, network, onnx_export, onnx_int8, routes
from pfnn_locomotion.scenes import demo_request

REDUCED = [p for p in onnx_export.PRECISIONS if p != "fp32"]
KEYS = (*network.MODES, routes.CONSTANT_CONTROL)  # every model path: constant mode on both its routes
# one step, inputs Xmean + 0.5 Xstd noise, joint positions (cm): int8 measured mean 0.12-0.14, max 1.8-2.4
STEP_MEAN_CM, STEP_MAX_CM = 0.3, 5.0
# whole animations (world cm, every joint and frame of the demo's characters): measured in
# benchmarks/bench_precision.py; bound a few times over it
ANIM_MEAN_CM = 5.0


@pytest.fixture(scope="module")
def inputs(pfnn_weights):
    rng = np.random.default_rng(3)
    w = pfnn_weights
    x = (w.Xmean + 0.5 * w.Xstd * rng.standard_normal((64, layout.X_DIM))).astype(np.float32)
    return x, rng.uniform(0, 2 * np.pi, len(x))


def test_block_quantization_round_trips_within_half_a_step():
    rng = np.random.default_rng(0)
    W = rng.standard_normal((7, 70))
    blob, scale = onnx_int8.quantize_blocks(W)
    assert blob.shape == (7, 3, onnx_int8.BLOCK) and blob.dtype == np.uint8 and scale.shape == (21,)
    err = np.abs(onnx_int8.dequantize_blocks(blob, scale, 70) - W)
    step = np.repeat(scale.reshape(7, 3), onnx_int8.BLOCK, 1)[:, :70]
    assert (err <= 0.5 * step + 1e-7).all()


def test_column_quantization_round_trips_within_half_a_step():
    rng = np.random.default_rng(1)
    W = rng.standard_normal((9, 40)) * np.linspace(0.1, 3, 9)[:, None]
    q, scale = onnx_int8.quantize_columns(W)
    assert scale.shape == (9,) and np.abs(q).max() == 127 and (q == np.round(q)).all()
    assert (np.abs(q * scale[:, None] - W) <= 0.5 * scale[:, None] + 1e-12).all()


def test_input_gain_keeps_layer_0s_product():
    rng = np.random.default_rng(2)
    W0, x = rng.standard_normal((6, 11)), rng.standard_normal(11)
    W0[:, 3] = 0.0  # an input no output reads keeps gain 1
    g = onnx_int8.input_gain(W0)
    assert g[3] == 1.0 and np.allclose(np.abs(W0 / g).max(0)[[0, 1, 2, 4]], 1.0)
    np.testing.assert_allclose((W0 / g) @ (g * x), W0 @ x, rtol=1e-12)


def test_int8_forms_per_mode(pfnn_weights):
    """constant: MatMulNBits (the cheapest at batch 1); linear and cubic: per-row quantized integer products,
    cheaper per row at batch 8 and 64, in this CPU's form (`onnx_int8.mixed_form`): "integer" (layer 0 uint8 x
    uint8, the hidden layers 7-bit activations x int8: no int16 saturation on AVX2) or, with VNNI, "vnni" (every
    layer 8-bit activations x int8); see onnx_int8's docstring."""
    import onnx

    models = onnx_export.verified_models(pfnn_weights, network.MODES, precision="int8")
    vnni = onnx_int8.mixed_form() == "vnni"
    assert vnni == onnx_int8.has_vnni()
    for mode, ops in (
        ("constant", {"MatMulNBits"}),
        ("linear", {"MatMulIntegerToFloat"}),
        ("cubic", {"MatMulIntegerToFloat"}),
    ):
        graph = onnx.load_from_string(models[mode][0]).graph
        found = {n.op_type for n in graph.node} & {"MatMulNBits", "MatMulIntegerToFloat", "MatMulInteger", "Gemm"}
        assert found == ops, mode
        if mode != "constant":
            _check_integer_form(graph, vnni)


def _check_integer_form(graph, vnni: bool) -> None:
    """The weights' types and the activation levels each layer's `Div` reads, as `onnx_int8._int_layer` builds
    them for the form."""
    import onnx
    from onnx import numpy_helper

    types = {t.name: t.data_type for t in graph.initializer if t.name.startswith("Wq")}
    first = onnx.TensorProto.INT8 if vnni else onnx.TensorProto.UINT8
    assert types == {"Wq0": first, "Wq1": onnx.TensorProto.INT8, "Wq2": onnx.TensorProto.INT8}
    consts = {
        t.name: float(numpy_helper.to_array(t).item()) for t in graph.initializer if t.name in ("q255", "qhidden")
    }
    levels = [consts[n.input[0]] for n in graph.node if n.op_type == "Div"]
    assert levels == ([255.0] * 3 if vnni else [255.0, consts["qhidden"], consts["qhidden"]])
    if not vnni:
        assert 2 * consts["qhidden"] * 127 <= 32767  # vpmaddubsw's int16


@pytest.mark.parametrize("form", ["integer", "vnni"])
def test_both_integer_forms_build_and_stay_close(pfnn_weights, weights_dir, inputs, form):
    """Each integer form as built (whatever this CPU runs): its layers, and where this CPU can run it exactly
    ("integer" anywhere, "vnni" with VNNI) one step against float32 and rows independent of the batch."""
    import onnxruntime as ort

    from pfnn_locomotion.engine import threads, weights

    w = pfnn_weights
    cp = weights.recover_control_points(w)
    model = onnx_int8.mixed_model(
        onnx_int8.fold_output(cp.layers, w.Ystd, w.Ymean), w.Xmean, w.Xstd, 4, "coef", "k", form
    )
    _check_integer_form(model.graph, form == "vnni")
    if form == "vnni" and not onnx_int8.has_vnni():
        pytest.skip("this CPU has no VNNI: the vnni form's 8-bit products would saturate here")
    sess = ort.InferenceSession(
        model.SerializeToString(), threads.session_options(1), providers=["CPUExecutionProvider"]
    )
    x, phase = inputs
    coef = np.asarray(weights.catmull_rom_coefficients(phase), np.float32)
    got = sess.run(None, {"x": x, "coef": coef})[0]
    ref = network.shared_network(weights_dir, precision="fp32").evaluate(x, phase, "cubic")
    jp = np.abs(got - ref)[:, layout.Y_JOINT_POS]
    assert jp.mean() < STEP_MEAN_CM and jp.max() < STEP_MAX_CM
    alone = np.concatenate([sess.run(None, {"x": x[r : r + 1], "coef": coef[r : r + 1]})[0] for r in range(0, 64, 9)])
    np.testing.assert_array_equal(got[::9], alone)


@pytest.mark.parametrize("precision", REDUCED)
@pytest.mark.parametrize("mode", KEYS)
def test_one_step_against_float32(weights_dir, inputs, precision, mode):
    x, phase = inputs
    ref = network.shared_network(weights_dir, precision="fp32")
    net = network.shared_network(weights_dir, precision=precision)
    assert net.precision == precision
    defined = "constant" if mode == routes.CONSTANT_CONTROL else mode  # against float32's bins: the mode's definition
    for rows in (slice(0, 1), slice(0, 8)):  # batch 1 and a small batch: the reduced models themselves
        d = np.abs(net.evaluate(x[rows], phase[rows], mode) - ref.evaluate(x[rows], phase[rows], defined))
        jp = d[:, layout.Y_JOINT_POS]
        assert jp.mean() < STEP_MEAN_CM and jp.max() < STEP_MAX_CM
        assert jp.max() > 0  # really another model


@pytest.mark.parametrize("precision", REDUCED)
def test_rows_do_not_depend_on_the_rest_of_the_batch(weights_dir, inputs, precision):
    x, phase = inputs
    net = network.shared_network(weights_dir, precision=precision)
    for mode in network.MODES:  # one bin (pair) for constant and linear: the same model for every row
        phase = np.full(6, 0.3) if mode != "cubic" else phase
        together = net.evaluate(x[:6], phase[:6], mode)
        alone = np.concatenate([net.evaluate(x[r : r + 1], phase[r : r + 1], mode) for r in range(6)])
        np.testing.assert_array_equal(together, alone)


@pytest.mark.parametrize(
    ("precision", "threads"), [(p, 1) for p in onnx_export.PRECISIONS] + [(p, 2) for p in network.ROWS_INDEPENDENT]
)
def test_a_rows_bits_never_depend_on_which_rows_share_its_batch(weights_dir, inputs, precision, threads):
    """What sharding a crowd and continuous batching rely on (one onnxruntime thread, as the crowd Job and
    `bench_crowd` run; for the precisions whose rows lanes of different requests share calls at, `int8`, also
    with two): 64 rows over spread phases, evaluated together, in uneven slices and alone, agree to the bit in
    every mode (no path is chosen by the batch's size or spread), and so do rows sharing one bin's session call
    (constant, linear) beside other rows and alone."""
    x, phase = inputs
    net = network.Network(weights_dir, precision=precision, threads=threads)
    assert net.rows_independent == (precision in network.ROWS_INDEPENDENT)
    for mode in KEYS:
        together = net.evaluate(x, phase, mode)
        sliced = np.concatenate([net.evaluate(x[a:b], phase[a:b], mode) for a, b in ((0, 5), (5, 21), (21, 64))])
        alone = np.concatenate([net.evaluate(x[r : r + 1], phase[r : r + 1], mode) for r in range(0, 64, 9)])
        np.testing.assert_array_equal(together, sliced, err_msg=mode)
        np.testing.assert_array_equal(together[::9], alone, err_msg=mode)
        if precision in network.ROWS_INDEPENDENT:  # one call of many rows in one bin (pair), as lanes share it
            same = np.full(len(x), phase[0])
            one_call = net.evaluate(x, same, mode)
            for a, b in ((0, 1), (1, 9), (9, 40), (40, 64)):
                np.testing.assert_array_equal(one_call[a:b], net.evaluate(x[a:b], same[a:b], mode), err_msg=mode)


@pytest.mark.parametrize("precision", REDUCED)
def test_animation_against_float32(weights_dir, precision):
    from pfnn_locomotion.codec import Locomotion
    from pfnn_locomotion.engine.engine import Engine

    def positions(p):
        loco = Locomotion(engine=Engine(weights=weights_dir, network=network.shared_network(weights_dir, precision=p)))
        res = loco.animate(demo_request(weights_dir)[0])
        return [np.asarray(c.joint_positions_cm, np.float64) for c in res.characters]

    for a, b in zip(positions("fp32"), positions(precision)):
        n = min(len(a), len(b)) // 3 * 3
        d = np.linalg.norm((a[:n] - b[:n]).reshape(-1, 3), axis=1)
        assert d.mean() < ANIM_MEAN_CM


@pytest.mark.parametrize("precision", REDUCED)
def test_reduced_models_are_exported_and_verified_like_float32(monkeypatch, tmp_path, pfnn_weights, precision):
    monkeypatch.setenv("PFNN_CACHE", str(tmp_path / "cache"))
    models = onnx_export.verified_models(pfnn_weights, ("cubic",), precision=precision)
    out_dir = onnx_export.onnx_cache_dir(pfnn_weights)
    name = onnx_export.model_paths(out_dir, precision)["cubic"][0].name
    form = onnx_int8.mixed_form() if precision == "int8" else "integer"
    assert name == f"{precision}_cubic.onnx" if form == "integer" else f"{precision}_{form}_cubic.onnx"
    assert onnx_export.read_export(out_dir)["sha256"].keys() == {name}
    assert models["cubic"] == [(out_dir / name).read_bytes()]
    (out_dir / name).write_bytes(b"swapped")
    assert onnx_export.verified_models(pfnn_weights, ("cubic",), precision=precision) == models


def test_unknown_precision_is_refused(weights_dir, monkeypatch):
    with pytest.raises(ValueError, match="precision"):
        network.Network(weights_dir, modes=("cubic",), precision="fp8")
    monkeypatch.setenv("PFNN_PRECISION", "int4")
    with pytest.raises(ValueError, match="precision"):
        network.default_precision()


def test_has_vnni_says_whether_uint8_by_int8_products_are_exact():
    """`onnx_int8.has_vnni` (the vnni form's condition) against numpy's integer product on a layer-sized random
    uint8 x int8 product (K = 342, rows 1 and 8): exact where it says so; where it does not, its probe's
    255 x 127 sums really saturate."""
    rng = np.random.default_rng(4)
    w = rng.integers(-127, 128, (342, 64)).astype(np.int8)
    sess = onnx_int8.matmul_integer_session(w)
    exact = []
    for m in (1, 8):
        a = rng.integers(0, 256, (m, 342)).astype(np.uint8)
        a[0] = 255  # a row of the largest activations: pairs of 255 x 127 reach past int16
        exact.append(np.array_equal(sess.run(None, {"a": a})[0], a.astype(np.int64) @ w.astype(np.int64)))
    if onnx_int8.has_vnni():
        assert all(exact)
    else:
        assert not all(exact)
