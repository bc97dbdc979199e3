"""The ONNX cache is checked, not trusted: every cached model is verified against the sha256 recorded in
export.json when it was exported; a modified, missing or unrecorded model is exported again, and one that
still does not match fails clearly. In a throw-away PFNN_CACHE, one mode (cubic: one file) to stay fast."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from pfnn_locomotion.engine import onnx_export

CUBIC = ("cubic",)


@pytest.fixture
def cache(monkeypatch, tmp_path, pfnn_weights):
    monkeypatch.setenv("PFNN_CACHE", str(tmp_path / "cache"))
    out_dir = onnx_export.onnx_cache_dir(pfnn_weights)
    assert str(out_dir).startswith(str(tmp_path))
    return out_dir


def _exports(pfnn_weights):
    names = []
    models = onnx_export.verified_models(pfnn_weights, CUBIC, progress=lambda d, t, n: names.append(n))
    return models, names


def test_the_export_records_each_models_hash(cache, pfnn_weights):
    models, names = _exports(pfnn_weights)
    assert names == ["cubic.onnx"]  # only the mode asked for
    record = json.loads((cache / "export.json").read_text())
    data = (cache / "cubic.onnx").read_bytes()
    assert record["sha256"] == {"cubic.onnx": hashlib.sha256(data).hexdigest()}
    assert models["cubic"] == [data]
    assert _exports(pfnn_weights)[1] == []  # verified: nothing exported again


def test_a_tampered_model_is_exported_again(cache, pfnn_weights):
    genuine, _ = _exports(pfnn_weights)
    model = cache / "cubic.onnx"
    tampered = bytearray(model.read_bytes())
    tampered[len(tampered) // 2] ^= 0xFF  # a weight changed, same size
    model.write_bytes(bytes(tampered))
    models, names = _exports(pfnn_weights)
    assert names == ["cubic.onnx"]
    assert models == genuine and model.read_bytes() == genuine["cubic"][0]


def test_a_cache_without_recorded_hashes_is_exported_again(cache, pfnn_weights):
    _exports(pfnn_weights)
    record = json.loads((cache / "export.json").read_text())
    del record["sha256"]  # a cache written before the hashes were recorded
    (cache / "export.json").write_text(json.dumps(record))
    assert _exports(pfnn_weights)[1] == ["cubic.onnx"]


def test_a_model_that_still_does_not_match_fails_clearly(cache, pfnn_weights, monkeypatch):
    _exports(pfnn_weights)
    (cache / "cubic.onnx").write_bytes(b"not the model")
    monkeypatch.setattr(onnx_export, "export_all", lambda *a, **k: None)  # something else keeps writing there
    with pytest.raises(onnx_export.OnnxCacheError, match=r"cubic\.onnx do not match the sha256 recorded"):
        onnx_export.verified_models(pfnn_weights, CUBIC)


def test_the_network_runs_the_genuine_model_over_a_tampered_cache(cache, pfnn_weights, weights_dir):
    from pfnn_locomotion.engine.network import Network

    x = np.random.default_rng(0).normal(size=(3, 342)).astype(np.float32) * 0.1
    phase = np.array([0.3, 2.0, 5.0])
    reference = Network(weights_dir, modes=CUBIC, threads=1, precision="fp32").evaluate(x, phase, "cubic")
    model = cache / "cubic.onnx"
    data = bytearray(model.read_bytes())
    data[-5] ^= 0x01
    model.write_bytes(bytes(data))
    again = Network(weights_dir, modes=CUBIC, threads=1, precision="fp32").evaluate(x, phase, "cubic")
    assert np.array_equal(again, reference)
