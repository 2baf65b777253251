"""Feature layouts and training samples on real fixture takes: decode(encode(truth)) is the truth,
the layout is a snapshot, pack/unpack round-trips, and mirroring is an exact left/right swap."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from model_runtime import features as FT, motion, quat
from model_runtime.skeleton import SKELETON
from tests import reference_decoding
from training import bvh
from training.prepare import load_prepared, prepare_take
from training.samples import SampleBank, SampleConfig

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
NAMES = ("walk", "wave", "run")
TOL = 1e-4


def fake_phases(n_frames: int) -> np.ndarray:
    """(F, C, 3) phases advancing at 1..C Hz with amplitude 1 (what the bank needs; values are irrelevant here)."""
    t = np.arange(n_frames)[:, None] / FT.FPS
    f = np.arange(1, FT.PHASE_CHANNELS + 1)[None, :] * np.ones_like(t)
    return np.stack([f * t, f, np.ones_like(f * t)], -1).astype(np.float32)


def quat_distance(a, b) -> float:
    """Largest min(|a - b|, |a + b|) over the batch: ~ half the angle, well conditioned near zero
    (unlike arccos of the dot product)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.minimum(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1)).max())


@pytest.fixture(scope="module")
def takes(tmp_path_factory):
    out = tmp_path_factory.mktemp("prepared")
    metas = [{"name": f"fixture-{n}", "path": str(FIXTURES / f"{n}.bvh"), "part": "fixtures",
              "content": n, "style": "normal"} for n in NAMES]
    for m in metas:
        prepare_take(m, out)
    (out / "takes.json").write_text(json.dumps(metas))
    return load_prepared(out)


@pytest.fixture(scope="module")
def bank(takes):
    return SampleBank(takes, [{p + "phase": fake_phases(len(t["std_world_pos"])) for p in ("std_", "mir_")}
                              for t in takes])


@pytest.fixture(scope="module")
def drawn(bank):
    """512 samples (half of them cold starts) and their (X, Y)."""
    rng = np.random.default_rng(5)
    cfg = SampleConfig(cold_share=0.5)
    seq, i, k, age, drop, _ = bank.draw(rng, 512, cfg)
    X, Y = bank.build(seq, i, k, age, drop, cfg=cfg)
    return (seq, i, k, age, drop), X, Y


# ---------------------------------------------------------------- encode -> decode round trip
def test_decoding_the_encoded_truth_gives_the_next_pose_and_roots(bank, drawn):
    (seq, i, k, _age, _drop), _X, Y = drawn
    A = bank.a
    base = bank.starts[seq]
    fi, fn, fg = base + i, base + i + 1, base + i + k
    E = dict(root_pos=A["root_pos"][fi], root_rot=A["root_rot"][fi])
    G = dict(goal_pos=A["root_pos"][fg], goal_rot=A["root_rot"][fg])
    N_p, N_r, N_v = A["root_pos"][fn], A["root_rot"][fn], A["root_vel"][fn]

    roots = reference_decoding.decode_root(Y, **E, **G)
    for key in ("ego", "goal"):
        p, r, v = roots[key]
        np.testing.assert_allclose(p, N_p, atol=TOL)
        np.testing.assert_allclose(v, N_v, atol=TOL)
        assert quat_distance(r, N_r) <= TOL

    keys = (i + 1)[:, None] + FT.KEY_STEP * np.arange(1, FT.FUTURE_KEYS + 1)[None]
    fp = bank._root_pos(seq, keys)
    fflat = bank._frames(seq, keys)
    ff = quat.rotate(A["root_rot"][fflat], np.broadcast_to(FT.Z_AXIS, fp.shape))
    traj = reference_decoding.decode_traj(Y, next_root_pos=N_p, next_root_rot=N_r, **G)
    for key in ("ego", "goal"):
        p, d, v = traj[key]
        np.testing.assert_allclose(p, fp, atol=TOL)
        np.testing.assert_allclose(d, ff, atol=TOL)
        np.testing.assert_allclose(v, A["root_vel"][fflat], atol=TOL)

    fwd, up = FT.axes(A["world_rot"][fn].astype(np.float64))
    pose = reference_decoding.decode_pose(Y, next_root_pos=N_p, next_root_rot=N_r, goal_rot=G["goal_rot"],
                          target_pos=A["world_pos"][fg])
    for key in ("ego", "goal"):
        p, f, u, v = pose[key]
        np.testing.assert_allclose(p, A["world_pos"][fn], atol=TOL)
        np.testing.assert_allclose(f, fwd, atol=TOL)
        np.testing.assert_allclose(u, up, atol=TOL)
        np.testing.assert_allclose(v, A["world_vel"][fn], atol=TOL)
    np.testing.assert_array_equal(reference_decoding.decode_contacts(Y), A["contacts"][fn])


def test_the_samples_are_not_trivial(bank, drawn):
    """The round trip above is only meaningful when the frames move: the next root differs from E, targets vary."""
    (seq, i, k, age, _), X, Y = drawn
    A = bank.a
    base = bank.starts[seq]
    step = np.linalg.norm(A["root_pos"][base + i + 1] - A["root_pos"][base + i], axis=-1)
    assert np.median(step) > 0.005                      # m per frame: the walks and the run move
    assert k.min() >= 1 and k.max() <= FT.MAX_TARGET_FRAMES and len(set(k.tolist())) > 20
    assert np.all(i + k <= bank.lens[seq] - 1)
    assert 0.3 < np.mean(age >= 0) < 0.7
    assert np.isfinite(X).all() and np.isfinite(Y).all()


# ---------------------------------------------------------------- layout snapshot
INPUT_SNAPSHOT = {
    "traj.pos": (0, 13, 2), "traj.dir": (26, 13, 2), "traj.vel": (52, 13, 2), "traj.time": (78, 13, 1),
    "style": (91, 1, 15), "state.pos": (106, 21, 3), "state.fwd": (169, 21, 3), "state.up": (232, 21, 3),
    "state.vel": (295, 21, 3), "target.pos": (358, 21, 3), "target.fwd": (421, 21, 3), "target.up": (484, 21, 3),
    "contacts": (547, 7, 5), "phase": (582, 65, 2),
}
OUTPUT_SNAPSHOT = {
    "root.ego": (0, 1, 6), "root.goal": (6, 1, 6), "traj.ego": (12, 6, 6), "traj.goal": (48, 6, 6),
    "pose.ego.pos": (84, 21, 3), "pose.ego.fwd": (147, 21, 3), "pose.ego.up": (210, 21, 3),
    "pose.ego.vel": (273, 21, 3), "pose.goal.pos": (336, 21, 3), "pose.goal.fwd": (399, 21, 3),
    "pose.goal.up": (462, 21, 3), "pose.goal.vel": (525, 21, 3), "contacts": (588, 1, 5), "phase": (593, 35, 4),
}


@pytest.mark.parametrize("layout,snapshot,size", [(FT.INPUT, INPUT_SNAPSHOT, 712), (FT.OUTPUT, OUTPUT_SNAPSHOT, 733)])
def test_layout_matches_the_snapshot(layout, snapshot, size):
    """A change here changes every trained model's contract: update the snapshot only on purpose (and retrain)."""
    assert {s.name: (layout.offset(s.name), s.count, s.width) for s in layout.slots} == snapshot
    assert layout.size == size == len(layout)


def test_gating_block_is_the_phase_slot_at_the_end():
    assert (FT.GATING.start, FT.GATING.stop) == (582, FT.INPUT.size)
    assert FT.MAIN == slice(0, 582)
    assert FT.OUTPUT.slice("pose.ego") == slice(84, 336)


@pytest.mark.parametrize("layout", [FT.INPUT, FT.OUTPUT], ids=["input", "output"])
def test_pack_unpack_round_trip(layout):
    rng = np.random.default_rng(0)
    values = {s.name: rng.standard_normal((4, 3, s.count, s.width)).astype(np.float32) for s in layout.slots}
    x = layout.pack(values)
    assert x.shape == (4, 3, layout.size) and x.dtype == np.float32
    back = layout.unpack(x)
    assert list(back) == [s.name for s in layout.slots]
    for s in layout.slots:
        np.testing.assert_array_equal(back[s.name], values[s.name])
        np.testing.assert_array_equal(layout.get(x, s.name), values[s.name])
        o = layout.offset(s.name)
        np.testing.assert_array_equal(x[..., o:o + s.size].reshape(values[s.name].shape), values[s.name])
    bad = dict(values, **{layout.slots[1].name: values[layout.slots[1].name][..., :-1]})
    with pytest.raises(ValueError, match=layout.slots[1].name):
        layout.pack(bad)
    with pytest.raises(KeyError, match=layout.slots[0].name):
        layout.pack({k: v for k, v in values.items() if k != layout.slots[0].name})
    with pytest.raises(ValueError):
        layout.unpack(x[..., 1:])


# ---------------------------------------------------------------- mirroring
@pytest.fixture(scope="module", params=NAMES)
def take_motion(request):
    return motion.from_bvh(bvh.read_bvh(FIXTURES / f"{request.param}.bvh"))


def test_mirroring_twice_gives_the_take_back(take_motion):
    m, mm = take_motion, motion.mirror(motion.mirror(take_motion))
    np.testing.assert_array_equal(mm.world_pos, m.world_pos)
    np.testing.assert_array_equal(mm.contacts, m.contacts)
    np.testing.assert_allclose(mm.root_pos, m.root_pos, atol=1e-12)
    np.testing.assert_allclose(mm.world_vel, m.world_vel, atol=1e-9)
    np.testing.assert_allclose(mm.root_vel, m.root_vel, atol=1e-9)
    for a in ("world_rot", "local_rot", "root_rot"):
        assert quat_distance(getattr(mm, a), getattr(m, a)) < 1e-6, a


def test_mirroring_swaps_left_and_right(take_motion):
    m, mm = take_motion, motion.mirror(take_motion)
    S = np.array([-1.0, 1.0, 1.0])
    names = SKELETON.names
    for j, name in enumerate(names):
        other = names.index(name[:-2] + {"_L": "_R", "_R": "_L"}[name[-2:]]) if name[-2:] in ("_L", "_R") else j
        assert SKELETON.mirror[j] == other
        np.testing.assert_array_equal(mm.world_pos[:, j], m.world_pos[:, other] * S)
    cj = list(SKELETON.contact_joints)
    for c, j in enumerate(cj):
        np.testing.assert_array_equal(mm.contacts[:, c], m.contacts[:, cj.index(SKELETON.mirror[j])])
    np.testing.assert_allclose(mm.root_pos, m.root_pos * S, atol=1e-12)
    # the facing is reflected: forward (x, z) -> (-x, z)
    fwd = quat.rotate(m.root_rot, np.broadcast_to(FT.Z_AXIS, m.root_pos.shape))
    mfwd = quat.rotate(mm.root_rot, np.broadcast_to(FT.Z_AXIS, m.root_pos.shape))
    np.testing.assert_allclose(mfwd, fwd * S, atol=1e-6)
    # a walk really has different left and right sides at a given frame
    left, right = names.index("Foot_L"), names.index("Foot_R")
    assert np.abs(m.world_pos[:, left] - m.world_pos[:, right]).max() > 0.1


def test_a_mirrored_sample_is_the_sample_with_left_and_right_swapped(bank, drawn):
    """X of the mirrored take = X of the take with x negated and joints/contacts swapped (root-space slots)."""
    (seq, i, k, age, drop), X, _ = drawn
    std = seq - seq % 2                     # the bank holds each take as (standard, mirrored)
    Xs, _ = bank.build(std, i, k, age, drop)
    Xm, _ = bank.build(std + 1, i, k, age, drop)
    s, m = FT.INPUT.unpack(Xs), FT.INPUT.unpack(Xm)
    S = np.array([-1.0, 1.0, 1.0], np.float32)
    mirror = list(SKELETON.mirror)
    for slot in ("state.pos", "state.vel", "target.pos"):
        np.testing.assert_allclose(m[slot], s[slot][:, mirror] * S, atol=1e-4, err_msg=slot)
    for slot in ("traj.pos", "traj.dir", "traj.vel"):
        np.testing.assert_allclose(m[slot], s[slot] * np.array([-1.0, 1.0], np.float32), atol=1e-4, err_msg=slot)
    cj = list(SKELETON.contact_joints)
    cm = [cj.index(SKELETON.mirror[j]) for j in cj]
    np.testing.assert_array_equal(m["contacts"], s["contacts"][..., cm])
    np.testing.assert_array_equal(m["traj.time"], s["traj.time"])
    assert np.abs(s["state.pos"][:, mirror] * S - s["state.pos"]).max() > 0.05   # the swap is not a no-op


def _phase_key_amplitudes(X):
    """|A u| of the 13 phase keys of every sample (B, keys, channels), keys oldest first."""
    ph = FT.INPUT.unpack(X)["phase"]
    return np.linalg.norm(ph.reshape(len(X), FT.TRAJ_KEYS, FT.PHASE_CHANNELS, 2), axis=-1)


def test_phases_are_zero_where_the_runtime_has_none(bank):
    """As at runtime: at a gap's first step every phase key is zero; `age` steps later exactly the keys before
    the gap's start are; samples with history may also start their phases at the key ('phaseless history')."""
    cfg = SampleConfig(cold_share=0.5, fresh_share=0.4, phaseless_history=0.5, cold_max_age=30)
    seq, i, k, age, drop, phase_age = bank.draw(np.random.default_rng(11), 4000, cfg)
    amp = _phase_key_amplitudes(bank.build(seq, i, k, age, drop, phase_age, cfg=cfg)[0])
    key_frames = i[:, None] + FT.KEY_STEP * (np.arange(FT.TRAJ_KEYS) - FT.TRAJ_KEYS // 2)[None]
    cold, warm_phaseless = age >= 0, (age < 0) & (phase_age >= 0)
    assert np.array_equal(phase_age[cold], age[cold])
    for group in (cold, warm_phaseless):
        fresh = group & (phase_age == 0)
        assert 0.3 < fresh.sum() / group.sum() < 0.6
        assert np.all(amp[fresh] == 0.0)
        later = group & (phase_age > 0)
        before = key_frames[later] < (i - phase_age)[later, None]
        assert np.all(amp[later][before] == 0.0) and np.all(amp[later][~before] > 0.5)
    real = (age < 0) & (phase_age < 0)
    assert 0.2 < real.mean() < 0.3 and np.all(amp[real] > 0.5)


def test_default_samples_zero_only_the_phases_before_a_cold_start(bank):
    cfg = SampleConfig(cold_share=0.5)
    seq, i, k, age, drop, phase_age = bank.draw(np.random.default_rng(12), 2000, cfg)
    assert np.array_equal(phase_age, age)
    amp = _phase_key_amplitudes(bank.build(seq, i, k, age, drop, phase_age, cfg=cfg)[0])
    key_frames = i[:, None] + FT.KEY_STEP * (np.arange(FT.TRAJ_KEYS) - FT.TRAJ_KEYS // 2)[None]
    start = np.where(age >= 0, i - age, -10**9)
    assert np.array_equal(np.all(amp == 0.0, axis=-1), key_frames < start[:, None])


def test_a_long_share_draws_target_offsets_past_max_target(bank):
    """long_share: that share of samples draws its target offset from 1..long_target (never past the take's
    end), the rest from 1..max_target; off (the default), the draw is exactly the one before the option.
    (Offsets scaled down to the short fixture takes: max_target 10, long_target 30.)"""
    cfg = SampleConfig(max_target=10, long_share=0.3, long_target=30)
    seq, i, k, *_ = bank.draw(np.random.default_rng(13), 4000, cfg)
    assert np.all(k >= 1) and np.all(k <= 30) and np.all(i + k <= bank.lens[seq] - 1)
    room = bank.lens[seq] - 1 - i >= 30                  # samples with room for a long offset
    assert room.sum() > 500
    far = (k > 10)[room].mean()                          # expected 0.3 x 2/3: two thirds of 1..30 lie past 10
    assert 0.15 < far < 0.25
    plain = bank.draw(np.random.default_rng(13), 4000, SampleConfig())
    off = bank.draw(np.random.default_rng(13), 4000, SampleConfig(long_share=0.0, long_target=30))
    for a, b in zip(plain, off, strict=True):
        np.testing.assert_array_equal(a, b)
    assert plain[2].max() <= FT.MAX_TARGET_FRAMES
