"""Damaged weights are refused at load: by the weights hash the model carries, else by an output probe."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import onnx
import pytest
from onnx import helper, numpy_helper

from model_runtime import Inbetweener, ModelError, integrity, plausibility, session
from tests.model_damage import bit_flipped_copy



def test_the_shipped_model_carries_the_hash_of_its_weights():
    path = session.default_model_path()
    meta = {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}
    assert meta[integrity.KEY_WEIGHTS_SHA256] == integrity.weights_sha256(path.read_bytes())
    assert session.ModelSession(path, threads=1).weights_verified


def test_the_hash_covers_exactly_the_initializers(tiny_model_path):
    """The spans the hash reads are the serialized initializers that onnx itself finds."""
    data = tiny_model_path.read_bytes()
    spans = integrity.initializer_spans(data)
    inits = onnx.load(str(tiny_model_path)).graph.initializer
    assert [data[a:b] for a, b in spans] == [t.SerializeToString() for t in inits]


def test_bit_flipped_weights_are_refused_by_the_hash(tmp_path):
    bad = bit_flipped_copy(session.default_model_path(), tmp_path / "flipped.onnx", n_bytes=4000)
    with pytest.raises(ModelError, match="flipped.onnx is damaged: its weights do not match the hash") as e:
        Inbetweener.load(bad, threads=1)
    assert "Reinstall the extension" in str(e.value)


def test_one_flipped_bit_is_enough():
    data = bytearray(session.default_model_path().read_bytes())
    a, b = max(integrity.initializer_spans(data), key=lambda s: s[1] - s[0])
    before = integrity.weights_sha256(data)
    data[(a + b) // 2] ^= 1
    assert integrity.weights_sha256(data) != before


def test_bit_flipped_weights_without_a_hash_fail_the_probe(tmp_path):
    bad = bit_flipped_copy(session.default_model_path(), tmp_path / "nohash.onnx", n_bytes=4000, keep_hash=False)
    s = session.ModelSession(bad, threads=1)
    assert not s.weights_verified
    Y = plausibility.first_step_outputs(s.run, s.styles)
    finite = np.isfinite(Y)
    print(f"bit-flipped model, first step: {np.count_nonzero(~finite)} non-finite of {Y.size}, "
          f"largest finite |Y| {np.abs(Y[finite]).max() if finite.any() else float('nan'):.3g}")
    with pytest.raises(ModelError, match="nohash.onnx gives implausible results on a standing pose"):
        Inbetweener.load(bad, threads=1)


def _scaled_outputs(src, dst, factor: float):
    """The model with its output Y multiplied by ``factor``: finite but absurd values."""
    m = onnx.load(str(src))
    for node in m.graph.node:
        node.output[:] = ["Y_unscaled" if o == "Y" else o for o in node.output]
    m.graph.initializer.append(numpy_helper.from_array(np.array(factor, np.float32), "Y_scale"))
    m.graph.node.append(helper.make_node("Mul", ["Y_unscaled", "Y_scale"], ["Y"]))
    onnx.save(m, str(dst))
    return dst


def test_finite_but_absurd_outputs_fail_the_probe(tiny_model_path, tmp_path):
    with pytest.raises(ModelError, match=r"outputs reach [0-9.e+]+ \(a trained model stays below 1000\)"):
        Inbetweener.load(_scaled_outputs(tiny_model_path, tmp_path / "huge.onnx", 1e9), threads=1)
    ok = Inbetweener.load(_scaled_outputs(tiny_model_path, tmp_path / "same.onnx", 1.0), threads=1)
    assert not ok.session.weights_verified  # no hash: probed, and plausible


def test_stamping_writes_only_the_hash_entry(tiny_model_path, tmp_path):
    path = tmp_path / "stamped.onnx"
    path.write_bytes(tiny_model_path.read_bytes())
    out = subprocess.run([sys.executable, "tools/stamp_model_hash.py", str(path)], capture_output=True, text=True,
                         cwd=session.default_model_path().parents[2], timeout=120)
    assert out.returncode == 0, out.stderr
    old, new = tiny_model_path.read_bytes(), path.read_bytes()
    assert integrity.with_metadata(new, integrity.KEY_WEIGHTS_SHA256, None) == old
    m_old, m_new = onnx.load(str(tiny_model_path)), onnx.load(str(path))
    assert m_old.graph.SerializeToString() == m_new.graph.SerializeToString()
    assert {p.key: p.value for p in m_new.metadata_props} == {
        **{p.key: p.value for p in m_old.metadata_props}, integrity.KEY_WEIGHTS_SHA256: integrity.weights_sha256(old)}
    assert session.ModelSession(path, threads=1).weights_verified
    assert integrity.stamped(new) == new  # stamping again changes nothing
