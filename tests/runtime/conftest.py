"""Fixtures of the runtime tests: the tiny model loaded, the model for quality tests, validation takes.

Quality tests are marked ``@pytest.mark.needs_model``: they use the shipped model
(``phasebetween_addon/models/phasebetween.onnx``) and FAIL with a message saying so
when it is missing. ``PHASEBETWEEN_TEST_MODEL=tiny`` (or a path to a model) runs
them on another model instead, to check that they execute; the tiny model has
learnt nothing, so their quality assertions are expected to fail on it.
"""
from __future__ import annotations

import os
import pathlib

import numpy as np
import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
MODEL_ENV = "PHASEBETWEEN_TEST_MODEL"
WALK_TAKES = 6


def pytest_configure(config):
    config.addinivalue_line("markers", "needs_model: needs the trained (shipped) model; fails if it is missing")


@pytest.fixture(scope="session")
def tiny(tiny_model_path):
    from model_runtime import Inbetweener
    return Inbetweener.load(tiny_model_path, threads=1)


def quality_model_path(tiny_path: pathlib.Path) -> pathlib.Path:
    from model_runtime.session import default_model_path
    choice = os.environ.get(MODEL_ENV, "")
    if choice == "tiny":
        return tiny_path
    path = pathlib.Path(choice) if choice else default_model_path()
    if not path.is_file():
        pytest.fail(f"needs_model: the trained model is missing at {path}. Train and export it "
                    f"(training/), or set {MODEL_ENV}=tiny (or a model path) to only check that this test runs.",
                    pytrace=False)
    return path


@pytest.fixture(scope="session")
def model(request, tiny_model_path):
    """The model for quality tests (the shipped one unless PHASEBETWEEN_TEST_MODEL says otherwise)."""
    from model_runtime import Inbetweener
    return Inbetweener.load(quality_model_path(tiny_model_path), threads=2)


@pytest.fixture(autouse=True)
def _needs_model_guard(request):
    if request.node.get_closest_marker("needs_model") is not None and "model" not in request.fixturenames:
        pytest.fail("a test marked needs_model must use the `model` fixture", pytrace=False)


def _prepared_dir():
    from training.prepare import default_out
    d = default_out()
    return d if (d / "DONE").exists() else None


def load_takes(names: list[str]) -> list[dict]:
    """Canonical arrays (training/prepare.py keys std_*/mir_*) of the named takes: from the prepared cache,
    else prepared now from the BVH files (training.data_access)."""
    from training import prepare
    d = _prepared_dir()
    if d is None:
        from training.data_access import dataset_root
        root = dataset_root()
        d = REPO / ".cache" / "runtime-test-takes" / prepare.code_fingerprint()
        d.mkdir(parents=True, exist_ok=True)
        takes = {t["name"]: t for t in prepare.find_takes(root) if t["name"] in set(names)}
        for t in takes.values():
            prepare.prepare_take(t, d)
        res = []
        for n in names:
            with np.load(d / f"{n}.npz") as z:
                res.append({k: z[k] for k in z.files})
        return res
    return prepare.load_prepared(d, names)


def validation_names() -> list[str]:
    split = REPO / "training" / "validation_split.txt"
    return sorted(ln.strip() for ln in split.read_text().splitlines() if ln.strip() and not ln.startswith("#"))


@pytest.fixture(scope="session")
def walk_takes() -> list[dict]:
    """A deterministic handful of validation walks (dataset-2 'walk' content, then dataset-1 walks)."""
    names = validation_names()
    walks = [n for n in names if n.startswith("dataset-2_walk_")] + \
            [n for n in names if n.startswith("dataset-2_walk-turn")] + \
            [n for n in names if n.startswith("dataset-1_walk")]
    return load_takes(walks[:WALK_TAKES])


@pytest.fixture(scope="session")
def turn_takes() -> list[dict]:
    """Validation walks along curved paths (dataset-2 walk-turn-left / -right), deterministic."""
    names = validation_names()
    left = [n for n in names if n.startswith("dataset-2_walk-turn-left_")][:3]
    right = [n for n in names if n.startswith("dataset-2_walk-turn-right_")][:3]
    return load_takes(left + right)


@pytest.fixture(scope="session")
def style_walk_takes() -> list[dict]:
    """The first validation walk of each dataset-2 style (dataset-2 'walk' content), in model_runtime.styles order."""
    from model_runtime.styles import STYLES
    names = validation_names()
    return load_takes([next(n for n in names if n.startswith(f"dataset-2_walk_{s}_")) for s in STYLES[:7]])


@pytest.fixture(scope="session")
def varied_takes() -> list[dict]:
    """One validation take of each dataset-2 content (deterministic: the first by name)."""
    names = [n for n in validation_names() if n.startswith("dataset-2_")]
    seen, pick = set(), []
    for n in names:
        content = n.split("_")[1]
        if content not in seen:
            seen.add(content)
            pick.append(n)
    return load_takes(pick)


def make_key_request(take: dict, start: int, length: int, **kw):
    """GapRequest from frames start and start+length of a take (Hips position = world_pos of joint 0)."""
    from model_runtime import GapRequest
    q = take["std_local_rot"].astype(np.float64)
    p = take["std_world_pos"][:, 0].astype(np.float64)
    return GapRequest(q[start], p[start], q[start + length], p[start + length], length / 30.0, **kw)


@pytest.fixture(scope="session")
def key_request():
    """make_key_request(take, start, length, **GapRequest fields) -> GapRequest between two frames of a take."""
    return make_key_request


def floor_held_legs(res, req, frames) -> list[int]:
    """Joints of the legs whose foot the floor pass holds at any of ``frames`` (indices into the result): ankle,
    ball or toe tips no higher than 0.1 mm above the keys' floor, with foot IK on. There the floor wins
    over the landing's continuation into the key (docs/features.md §Floor)."""
    from model_runtime import floor, quat
    from model_runtime.floor_clamp import TOES
    from model_runtime.skeleton import FOOT_JOINTS, LEG_CHAINS, SKELETON
    if not req.foot_ik:
        return []
    keys = [quat.fk(np.asarray(q, float)[None], np.asarray(p, float)[None], SKELETON.offsets, SKELETON.parents)[0][0]
            for q, p in ((req.start_local_rot, req.start_hips_pos), (req.target_local_rot, req.target_hips_pos))]
    ground = floor.keys_floor(np.stack(keys))
    if ground is None:
        return []
    wp, wr = quat.fk(res.local_rot[frames], res.hips_pos[frames], SKELETON.offsets, SKELETON.parents)
    clear = floor.foot_clearance(wp[:, FOOT_JOINTS, 1], wp[:, TOES, 1])
    tips = floor.toe_tip_heights(wp[:, TOES, 1], quat.to_matrix(wr)[:, TOES])
    held = (clear <= ground + 1e-4) | (tips <= ground + floor.STANCE_TOE_HEIGHT + 1e-4)   # at the floor, or below
    #                                                                      it where the leg could not reach
    return [j for side, chain in enumerate(LEG_CHAINS) if held[:, side].any()
            for j in (chain[0], chain[1], chain[2], TOES[side])]


def planted_into_key_legs(res, req, frames, key: int) -> list[int]:
    """Joints of the legs whose ball (Toes joint) stays within 1 mm (horizontally) of where the key has it on
    ``frames`` (indices into the result), with foot IK on: the foot IK holds a foot planted at a key there
    (docs/features.md §Foot IK), and the held foot wins over the landing's continuation into the key."""
    from model_runtime import quat
    from model_runtime.floor_clamp import TOES
    from model_runtime.skeleton import LEG_CHAINS, SKELETON
    if not req.foot_ik:
        return []
    q, p = ((req.start_local_rot, req.start_hips_pos), (req.target_local_rot, req.target_hips_pos))[key]
    kp = quat.fk(np.asarray(q, float)[None], np.asarray(p, float)[None], SKELETON.offsets, SKELETON.parents)[0][0]
    wp = quat.fk(res.local_rot[frames], res.hips_pos[frames], SKELETON.offsets, SKELETON.parents)[0]
    off = np.linalg.norm((wp[:, TOES] - kp[list(TOES)])[..., [0, 2]], axis=-1)      # (frames, 2)
    return [j for side, chain in enumerate(LEG_CHAINS) if np.all(off[:, side] <= 1e-3)
            for j in (chain[0], chain[1], chain[2], TOES[side])]


def residuals_at_keys(res, req):
    """Largest |vector part| of the rotation residual and |position residual| at the start and target keys,
    continuing the returned frames one step (30 fps) to each key. The legs :func:`floor_held_legs` or
    :func:`planted_into_key_legs` names on the two frames next to a key are left out of that key's rotation
    residual."""
    from model_runtime import landing, quat
    q0 = quat.normalize(np.asarray(req.start_local_rot, float))
    q1 = quat.normalize(np.asarray(req.target_local_rot, float))
    r = res.local_rot
    c_end = landing.continue_rot(r[-2], r[-1], 1.0)
    c_start = landing.continue_rot(r[1], r[0], 1.0)

    def rot_err(a, b, held):
        keep = [j for j in range(len(a)) if j not in held]
        return np.max(np.abs(quat.hemisphere(quat.mul(a[keep], quat.conj(b[keep])))[..., 1:]))

    p = res.hips_pos
    return (rot_err(q1, c_end, floor_held_legs(res, req, [-2, -1]) + planted_into_key_legs(res, req, [-2, -1], 1)),
            np.max(np.abs(2 * p[-1] - p[-2] - req.target_hips_pos)),
            rot_err(q0, c_start, floor_held_legs(res, req, [0, 1]) + planted_into_key_legs(res, req, [0, 1], 0)),
            np.max(np.abs(2 * p[0] - p[1] - req.start_hips_pos)))


@pytest.fixture(scope="session")
def key_residuals():
    """residuals_at_keys(result, request) -> (rot_end, pos_end, rot_start, pos_start) largest residuals."""
    return residuals_at_keys
