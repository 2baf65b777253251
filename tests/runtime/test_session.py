"""Loading checks the model against the code; missing, corrupt and mismatching files give errors naming the problem."""
from __future__ import annotations

import json
import pathlib
import subprocess
import sys

import numpy as np
import onnx
import pytest

from model_runtime import Inbetweener, ModelError, RuntimeUnavailableError, contract, features, session
from tests.model_outputs import run_with_gating

REPO = pathlib.Path(__file__).resolve().parents[2]


def _meta(model) -> dict:
    return {p.key: p.value for p in model.metadata_props}


def _set_meta(model, meta: dict):
    del model.metadata_props[:]
    for k, v in meta.items():
        e = model.metadata_props.add()
        e.key, e.value = k, v


def test_tiny_model_loads_with_its_metadata(tiny):
    assert tiny.styles == tuple(features.contract()["styles"])
    assert {"name", "licence", "fps", "max_gap_s"} <= set(tiny.info)
    assert tiny.max_gap_s == tiny.info["max_gap_s"]
    assert tiny.session.n_experts == 4


def test_missing_file_names_the_path(tmp_path):
    with pytest.raises(ModelError, match="not found") as e:
        Inbetweener.load(tmp_path / "nope.onnx")
    assert "nope.onnx" in str(e.value)


@pytest.mark.parametrize("content", [b"", b"this is not a model", bytes(range(256)) * 40])
def test_corrupt_file_says_it_is_not_a_loadable_model(tmp_path, content):
    p = tmp_path / "bad.onnx"
    p.write_bytes(content)
    with pytest.raises(ModelError, match="not a loadable ONNX model") as e:
        Inbetweener.load(p)
    assert "bad.onnx" in str(e.value)


def test_truncated_model_is_corrupt(tmp_path, tiny_model_path):
    data = tiny_model_path.read_bytes()
    p = tmp_path / "cut.onnx"
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelError, match="not a loadable ONNX model"):
        Inbetweener.load(p)


def test_fingerprint_mismatch_names_the_differing_slots(tmp_path, tiny_model_path):
    model = onnx.load(str(tiny_model_path))
    meta = _meta(model)
    c = json.loads(meta[contract.KEY_CONTRACT])
    for s in c["input"]["slots"]:
        if s["name"] == "traj.time":
            s["space"] = "frames to target"
    c["output"]["slots"] = [s for s in c["output"]["slots"] if s["name"] != "contacts"]
    c["fps"] = 60
    meta[contract.KEY_CONTRACT] = json.dumps(c, sort_keys=True)
    meta[contract.KEY_FINGERPRINT] = features.fingerprint(c)
    _set_meta(model, meta)
    p = tmp_path / "old.onnx"
    onnx.save(model, str(p))
    with pytest.raises(ModelError) as e:
        Inbetweener.load(p)
    msg = str(e.value)
    assert "traj.time" in msg and "'contacts' only in the code" in msg and "fps" in msg
    assert "different features" in msg


def test_edited_contract_with_the_old_fingerprint_is_caught(tmp_path, tiny_model_path):
    model = onnx.load(str(tiny_model_path))
    meta = _meta(model)
    c = json.loads(meta[contract.KEY_CONTRACT])
    c["styles"] = c["styles"][:-1]
    meta[contract.KEY_CONTRACT] = json.dumps(c, sort_keys=True)
    _set_meta(model, meta)
    p = tmp_path / "edited.onnx"
    onnx.save(model, str(p))
    with pytest.raises(ModelError, match="styles"):
        Inbetweener.load(p)


def test_model_without_metadata_is_refused(tmp_path, tiny_model_path):
    model = onnx.load(str(tiny_model_path))
    _set_meta(model, {})
    p = tmp_path / "bare.onnx"
    onnx.save(model, str(p))
    with pytest.raises(ModelError, match="not exported by PhaseBetween"):
        Inbetweener.load(p)


def test_info_must_name_the_licence(tmp_path, tiny_model_path):
    model = onnx.load(str(tiny_model_path))
    meta = _meta(model)
    info = json.loads(meta[contract.KEY_INFO])
    del info["licence"]
    meta[contract.KEY_INFO] = json.dumps(info)
    _set_meta(model, meta)
    p = tmp_path / "nolicence.onnx"
    onnx.save(model, str(p))
    with pytest.raises(ModelError, match="licence"):
        Inbetweener.load(p)


def test_wrong_input_width_is_refused(tmp_path, tiny_model_path):
    model = onnx.load(str(tiny_model_path))
    model.graph.input[0].type.tensor_type.shape.dim[1].dim_value = features.INPUT.size + 1
    p = tmp_path / "wide.onnx"
    onnx.save(model, str(p))
    with pytest.raises(ModelError):
        Inbetweener.load(p)


def test_missing_onnxruntime_raises_runtime_unavailable(monkeypatch, tiny_model_path):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)     # makes `import onnxruntime` raise ImportError
    with pytest.raises(RuntimeUnavailableError, match="onnxruntime"):
        Inbetweener.load(tiny_model_path)


def test_package_import_does_not_import_onnxruntime():
    code = ("import sys; import model_runtime; assert 'onnxruntime' not in sys.modules; "
            "from model_runtime import GapRequest, InputError; assert 'onnxruntime' not in sys.modules; "
            "from model_runtime import Inbetweener; assert 'onnxruntime' not in sys.modules; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_default_model_path_points_at_the_add_on_models_folder():
    p = session.default_model_path()
    assert p.name == "phasebetween.onnx" and p.parent.name == "models"


def test_threads_setting_and_run(tiny_model_path):
    s = session.ModelSession(tiny_model_path, threads=1)
    X = np.zeros((3, features.INPUT.size), np.float32)
    y, g = run_with_gating(s, X)
    assert y.shape == (3, features.OUTPUT.size) and np.allclose(g.sum(1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(s.run(X), y)


def test_one_thread_by_default_and_idle_threads_never_spin(tiny_model_path):
    """The default is one intra-op thread; with more, idle workers block instead of spinning, so a fill leaves
    no core busy behind it (the setting is read back from the live session)."""
    import time

    ib = Inbetweener.load(tiny_model_path)
    opts = ib.session._sess.get_session_options()
    assert session.DEFAULT_THREADS == 1 and opts.intra_op_num_threads == 1
    two = session.ModelSession(tiny_model_path, threads=2)
    opts = two._sess.get_session_options()
    assert opts.intra_op_num_threads == 2
    assert opts.get_session_config_entry("session.intra_op.allow_spinning") == "0"
    X = np.zeros((16, features.INPUT.size), np.float32)
    for _ in range(50):
        two.run(X)
    c0 = time.process_time()
    time.sleep(0.5)
    assert time.process_time() - c0 < 0.1          # a spinning worker would burn about 0.5 s here
