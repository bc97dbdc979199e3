"""The inference core on the real weights: control points, ONNX models of every mode against a float64
numpy reference, skeleton and rotation maths."""

from __future__ import annotations

import re

import numpy as np
import pytest

from pfnn_locomotion.engine import kernels, layout, network, onnx_export, quat
from pfnn_locomotion.engine import skeleton as S
from pfnn_locomotion.engine import weights as W


@pytest.fixture(scope="module")
def fp32(weights_dir):
    """The float32 network (the default precision may be a reduced one: tests/test_precision.py)."""
    return network.shared_network(weights_dir, precision="fp32")


@pytest.fixture(scope="module")
def control_points(pfnn_weights):
    return W.recover_control_points(pfnn_weights)


@pytest.fixture(scope="module")
def inputs(pfnn_weights):
    """A few hundred inputs: random around the training mean (0.5 std) and the neutral (Ymean) pose."""
    rng = np.random.default_rng(7)
    w = pfnn_weights
    x = (w.Xmean + 0.5 * w.Xstd * rng.standard_normal((300, layout.X_DIM))).astype(np.float32)
    x[:20] = w.Xmean  # the mean input: standing in the Ymean pose on flat ground
    phase = rng.uniform(0, 2 * np.pi, len(x))
    return x, phase


def test_control_points_reconstruct_the_50_bins(control_points):
    assert control_points.max_abs_error < 1e-5


def test_spline_coefficients_sum_to_one_and_hit_control_points():
    p = np.linspace(0, 2 * np.pi, 101)
    c = W.catmull_rom_coefficients(p)
    assert np.allclose(c.sum(-1), 1.0)
    assert np.allclose(W.catmull_rom_coefficients(np.array([0, np.pi / 2, np.pi])), np.eye(4)[:3], atol=1e-12)


@pytest.mark.parametrize("mode", network.MODES)
def test_onnx_matches_float64_reference(fp32, pfnn_weights, control_points, inputs, mode):
    x, phase = inputs
    y = fp32.evaluate(x, phase, mode)
    ref = network.evaluate_reference(pfnn_weights, x, phase, mode, control_points)
    assert np.abs(y - ref).max() < 1e-4


def test_constant_mode_at_bin_phase_equals_that_bin(fp32, pfnn_weights, inputs):
    x = np.repeat(inputs[0][:1], 50, 0)
    phase = 2 * np.pi * np.arange(50) / 50
    y = fp32.evaluate(x, phase, "constant")
    for i in (0, 7, 25, 49):
        xn = (x[i].astype(np.float64) - pfnn_weights.Xmean) / pfnn_weights.Xstd
        h = xn
        for k, (Wk, bk) in enumerate(pfnn_weights.layers()):
            h = Wk[i].astype(np.float64) @ h + bk[i]
            if k < 2:
                h = np.where(h > 0, h, np.expm1(np.minimum(h, 0)))
        ref = h * pfnn_weights.Ystd + pfnn_weights.Ymean
        assert np.abs(y[i] - ref).max() < 1e-4


def test_cubic_is_the_exact_spline_not_the_reference_runtime_bins(fp32, pfnn_weights, inputs):
    """At bin 12's phase the true spline equals bin 12; the reference runtime's cubic mode (control points
    at bins 0, 12, 25, 37) would not."""
    x = inputs[0][:4]
    phase = np.full(4, 2 * np.pi * 12 / 50)
    yc = fp32.evaluate(x, phase, "cubic")
    yb = fp32.evaluate(x, phase, "constant")
    assert np.abs(yc - yb).max() < 2e-3


def test_models_are_cached_by_weights_hash(fp32, pfnn_weights):
    d = onnx_export.onnx_cache_dir(pfnn_weights)
    assert d == fp32.model_dir
    assert pfnn_weights.sha256[:16] in d.name
    paths = onnx_export.model_paths(d)
    assert len(paths["constant"]) == 50 and len(paths["linear"]) == 10 and len(paths["cubic"]) == 1
    assert all(p.is_file() for ps in paths.values() for p in ps)


@pytest.mark.parametrize("mode", ["constant", "linear"])
def test_small_batches_find_the_same_bins_as_the_numpy_path(fp32, inputs, mode, monkeypatch):
    """`Network._evaluate_small` (up to SMALL_BATCH rows: bins, pairs and mixes in Python floats) against the
    numpy grouping path, to the bit, on phases at and next to every bin edge and past 2 pi."""
    x, _ = inputs
    edges = 2 * np.pi * np.arange(W.N_BINS) / W.N_BINS
    phase = np.concatenate([edges, np.nextafter(edges, -1.0), np.nextafter(edges, 7.0), edges + 2 * np.pi])
    phase[0] = -1e-9  # just below 0: the last bin
    for a in range(0, len(phase), network.SMALL_BATCH):
        rows = slice(a, a + network.SMALL_BATCH)
        small = fp32.evaluate(x[: len(phase[rows])], phase[rows], mode)
        monkeypatch.setattr(network, "SMALL_BATCH", 0)
        grouped = fp32.evaluate(x[: len(phase[rows])], phase[rows], mode)
        monkeypatch.undo()
        np.testing.assert_array_equal(small, grouped)
    alone = [fp32.evaluate(x[:1], phase[r : r + 1], mode) for r in (0, 1, 55)]  # the batch-1 path too
    for r, y in zip((0, 1, 55), alone):
        np.testing.assert_array_equal(y[0], fp32.evaluate(x[:1].repeat(2, 0), phase[[r, r]], mode)[0])


def test_compiled_bins_and_coefficients_equal_numpys():
    # the batch path's compiled phase look-ups (kernels.phase_groups, kernels.spline_coefficients) to the bit
    rng = np.random.default_rng(6)
    phase = np.concatenate(
        [np.pi / 2 * np.arange(-4, 9), 2 * np.pi * np.arange(-50, 101) / 50, rng.uniform(-7, 14, 5000),
         [-1e-12, 2 * np.pi - 1e-12, -0.0, 1e-300]]
    )  # fmt: skip
    coef = np.full((len(phase), 4), np.nan, np.float32)
    kernels.spline_coefficients(phase, coef)
    assert coef.tobytes() == W.catmull_rom_coefficients(phase).astype(np.float32).tobytes()
    group, mix = np.full(len(phase), -1), np.full((len(phase), 2), np.nan, np.float32)
    kernels.phase_groups(phase, W.N_BINS, False, group, mix)
    np.testing.assert_array_equal(group, network.phase_bin(phase, W.N_BINS))
    kernels.phase_groups(phase, len(onnx_export.LINEAR_BINS), True, group, mix)
    idx, want = network.linear_mix(phase)
    np.testing.assert_array_equal(group, idx)
    assert mix.tobytes() == want.astype(np.float32).tobytes()


def test_network_rejects_bad_shapes(fp32):
    with pytest.raises(ValueError, match="342"):
        fp32.evaluate(np.zeros((2, 100), np.float32), np.zeros(2), "constant")


def test_missing_weights_error_lists_every_place_and_the_fix(monkeypatch, tmp_path):
    monkeypatch.setenv("PFNN_WEIGHTS", str(tmp_path / "nowhere"))
    monkeypatch.setenv("PFNN_CACHE", str(tmp_path / "cache"))
    with pytest.raises(W.WeightsError) as err:
        W.resolve_weights_dir(tmp_path / "explicit")
    msg = str(err.value)
    for where in ("--weights", "PFNN_WEIGHTS", "user cache", "weights link", "weights fetch"):
        assert where in msg


def test_manifest_verifies_the_shared_copy(weights_dir):
    rep = W.verify(weights_dir)
    assert rep.weights_ok and not rep.mismatched
    assert len([p for p in rep.ok if p.startswith("network/pfnn/")]) == 304


def test_verify_detects_a_modified_file(weights_dir, tmp_path):
    root = tmp_path / "copy"
    (root / "network" / "pfnn").mkdir(parents=True)
    for f in weights_dir.iterdir():
        (root / "network" / "pfnn" / f.name).symlink_to(f)
    bad = root / "network" / "pfnn" / "b2_003.bin"
    bad.unlink()
    data = bytearray((weights_dir / "b2_003.bin").read_bytes())
    data[0] ^= 1
    bad.write_bytes(bytes(data))
    rep = W.verify(root)
    assert rep.mismatched == ["network/pfnn/b2_003.bin"] and not rep.weights_ok


# ---- skeleton and rotations


def test_rest_transforms_reproduce_bvh_offsets(data_root):
    text = (data_root / "animations" / "rest.bvh").read_text()
    names = re.findall(r"(?:ROOT|JOINT)\s+(\S+)", text)
    sk = S.default_skeleton()
    assert list(sk.names) == names
    offsets = []
    for block in re.split(r"(?:ROOT|JOINT)\s+\S+", text)[1:]:
        offsets.append([float(v) for v in re.search(r"OFFSET\s+(\S+)\s+(\S+)\s+(\S+)", block).groups()])
    offsets = np.array(offsets) * 5.644
    assert np.abs(sk.rest_translation_cm[1:] - offsets[1:]).max() < 5e-3  # 5.644 is rounded
    parents = np.fromfile(data_root / "network" / "character_parents.bin", "<f4").astype(int)
    assert (sk.parents == parents).all()


def test_fk_matches_the_release_rest_matrices(data_root):
    sk = S.default_skeleton()
    X = np.fromfile(data_root / "network" / "character_xforms.bin", "<f4").reshape(31, 4, 4).astype(np.float64)
    glob = [None] * 31
    for j in range(31):
        glob[j] = X[j] if sk.parents[j] < 0 else glob[sk.parents[j]] @ X[j]
    _, pos = sk.rest_global()
    assert np.abs(pos - np.array([g[:3, 3] for g in glob])).max() < 5e-3  # float32 matrices


def test_quaternion_conversions_round_trip():
    rng = np.random.default_rng(0)
    q = quat.normalize(rng.standard_normal((500, 4)))
    q *= np.sign(q[:, :1])
    assert np.allclose(quat.from_matrix(quat.to_matrix(q)), q, atol=1e-9)
    v = rng.standard_normal((500, 3))
    assert np.allclose(quat.rotate(q, v), np.einsum("nij,nj->ni", quat.to_matrix(q), v))
    e = rng.uniform(-1, 1, (500, 3))
    qe = quat.from_network_expmap(e)
    assert np.allclose(qe[:, 0], np.cos(np.linalg.norm(e, axis=-1)), atol=1e-9)


def test_global_local_round_trip():
    sk = S.default_skeleton()
    rng = np.random.default_rng(1)
    local = quat.normalize(rng.standard_normal((7, 31, 4)))
    g, _ = S.forward_kinematics(sk, np.zeros((7, 3)), local)
    back = S.global_to_local(sk, g)
    assert np.allclose(np.abs(np.sum(back * local, -1)), 1.0, atol=1e-9)
