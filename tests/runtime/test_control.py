"""Trajectory control (tau along a path) and style control."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from model_runtime import quat
from model_runtime.features import INPUT, TRAJ_KEYS
from model_runtime.gapsetup import build_setup, validate
from model_runtime.rollout import rollout
from model_runtime.skeleton import SKELETON
from model_runtime.types import FillOptions


def _path_request(take, key_request, s, L, tau):
    path = take["std_root_pos"][s:s + L + 1].astype(float)
    return key_request(take, s, L, path=path, tau=tau)


def distance_to_polyline(points, line):
    """(N, 3) points, (P, 3) polyline -> (N,) horizontal distance to the nearest segment."""
    p = points[:, None, [0, 2]]
    a, b = line[None, :-1, [0, 2]], line[None, 1:, [0, 2]]
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-12), 0, 1)
    return np.min(np.linalg.norm(p - (a + t[..., None] * ab), axis=-1), axis=1)


def test_tau_zero_is_fully_autoregressive(tiny, walk_takes, key_request):
    take = walk_takes[1]
    free, = tiny.fill([key_request(take, 30, 45)], 30.0)
    with_path, = tiny.fill([_path_request(take, key_request, 30, 45, 0.0)], 30.0)
    odd = dataclasses.replace(key_request(take, 30, 45), path=np.array([[0.0, 0, 0], [5.0, 0, 5.0]]), tau=0.0)
    bent, = tiny.fill([odd], 30.0)
    for r in (with_path, bent):
        np.testing.assert_array_equal(r.local_rot, free.local_rot)
        np.testing.assert_array_equal(r.hips_pos, free.hips_pos)


def test_tau_one_feeds_the_path_as_the_future_trajectory(tiny, walk_takes, key_request):
    take = walk_takes[1]
    s, L = 30, 45
    req = _path_request(take, key_request, s, L, 1.0)
    setup = build_setup(validate(req, 0, 30.0, tiny.styles, tiny.max_gap_s), tiny.styles)
    seen = []
    rollout(lambda X: (seen.append(X.copy()), tiny.session.run(X))[1], [setup])
    goal, gq = setup.goal_pos, quat.yaw_from_forward(setup.goal_fwd)
    pivot = TRAJ_KEYS // 2
    # the path at constant speed over the gap (it is given by arc length), held at its end afterwards
    path = req.path * [1, 0, 1]
    arc = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=-1))])
    for n in (0, 10, 30):
        keys = INPUT.get(seen[n], "traj.pos")[0, pivot:]          # keys of frames n+1, n+6, ... in G
        frames = n + 1 + 5 * np.arange(TRAJ_KEYS - pivot)
        d = np.minimum(frames / L, 1.0) * arc[-1]
        at = np.stack([np.interp(d, arc, path[:, c]) for c in range(3)], -1)
        want = quat.inv_rotate(gq, at - goal)[:, [0, 2]]
        np.testing.assert_allclose(keys, want, atol=1e-5)


def _turning_gaps(take, lengths=(45, 60)):
    """(start, length) gaps of a take over which its facing turns the most (kept if by at least 30 degrees)."""
    f = quat.rotate(quat.normalize(take["std_root_rot"].astype(float)), np.array([0.0, 0.0, 1.0]))
    heading = np.unwrap(np.arctan2(f[:, 0], f[:, 2]))
    out = []
    for L in lengths:
        if len(heading) <= L + 1:
            continue
        turn = np.abs(heading[L:] - heading[:-L])
        s = int(np.argmax(turn))
        if turn[s] > np.radians(30):
            out.append((s, L))
    return out


def test_tau_pulls_the_character_root_onto_the_path(tiny, walk_takes, key_request):
    take = walk_takes[1]
    req = _path_request(take, key_request, 30, 45, 1.0)
    setup = build_setup(validate(req, 0, 30.0, tiny.styles, tiny.max_gap_s), tiny.styles)
    r = rollout(tiny.session.run, [setup])[0]
    np.testing.assert_allclose(r.root_pos, setup.desired[1:setup.steps + 1, :3], atol=1e-9)
    ref = rollout(tiny.session.run, [setup], FillOptions(path_pulls_root=False))[0]
    assert np.abs(ref.root_pos - setup.desired[1:setup.steps + 1, :3]).max() > 1e-3, "the reference does not"
    half = dataclasses.replace(req, tau=0.5)
    setup = build_setup(validate(half, 0, 30.0, tiny.styles, tiny.max_gap_s), tiny.styles)
    r = rollout(tiny.session.run, [setup])[0]
    assert np.abs(r.root_pos - setup.desired[1:setup.steps + 1, :3]).max() > 1e-3


@pytest.mark.needs_model
def test_tau_one_keeps_the_root_within_10cm_of_the_path(model, turn_takes, walk_takes, key_request):
    """The takes' own root paths (turning walks and straight walks), tau = 1: the Hips stay within 10 cm of
    the path over the gap."""
    gaps = [(t, g) for t in turn_takes for g in _turning_gaps(t)] + [(t, (10, 60)) for t in walk_takes[:2]]
    assert sum(1 for t, _ in gaps if any(t is u for u in turn_takes)) >= 6, "need curved validation paths"
    bad, worst = [], []
    for take, (s, L) in gaps:
        req = _path_request(take, key_request, s, L, 1.0)
        res, = model.fill([req], 30.0)
        d = distance_to_polyline(res.hips_pos, req.path)
        worst.append(d.max())
        if d.max() > 0.10:
            bad.append(f"{take['name']} frames {s}+{L}: max distance {100 * d.max():.1f} cm")
    print(f"\nHips from the path over {len(gaps)} gaps: worst {100 * max(worst):.1f} cm, mean of the gaps' worst "
          f"{100 * np.mean(worst):.1f} cm")
    assert not bad, "\n".join(bad)


def test_style_reaches_the_network_as_one_hot_scaled_by_strength_and_gain(tiny, walk_takes, key_request):
    one_hot, zeros = np.eye(len(tiny.styles))[2], np.zeros(len(tiny.styles))
    for style, strength, gain, want in (("AUTO", 1.0, 1.0, zeros), ("AUTO", 0.3, 4.0, zeros),
                                        (tiny.styles[2], 1.0, 1.0, one_hot),
                                        (tiny.styles[2], 0.25, 1.0, 0.25 * one_hot),
                                        (tiny.styles[2], 0.5, 4.0, 2.0 * one_hot)):
        req = key_request(walk_takes[0], 40, 10, style=style, style_strength=strength)
        setup = build_setup(validate(req, 0, 30.0, tiny.styles, tiny.max_gap_s), tiny.styles, style_gain=gain)
        seen = []
        rollout(lambda X, seen=seen: (seen.append(X.copy()), tiny.session.run(X))[1], [setup])
        for X in seen:
            np.testing.assert_array_equal(INPUT.get(X, "style")[0, 0], want.astype(X.dtype))


def test_style_strength_zero_is_auto_and_one_the_default(tiny, walk_takes, key_request):
    """Every fill of a batch: strength 0 gives exactly Auto's motion, 1 exactly the request without a strength."""
    base = [key_request(t, 20, 60) for t in walk_takes[:2]]
    style = tiny.styles[3]
    auto = tiny.fill(base, 30.0)
    zero = tiny.fill([dataclasses.replace(r, style=style, style_strength=0.0) for r in base], 30.0)
    full = tiny.fill([dataclasses.replace(r, style=style) for r in base], 30.0)
    one = tiny.fill([dataclasses.replace(r, style=style, style_strength=1.0) for r in base], 30.0)
    gained = tiny.fill([dataclasses.replace(r, style=style, style_strength=0.0) for r in base], 30.0,
                       options=FillOptions(style_gain=4.0))
    for a, z, f, o, gz in zip(auto, zero, full, one, gained, strict=False):
        np.testing.assert_array_equal(z.local_rot, a.local_rot)
        np.testing.assert_array_equal(z.hips_pos, a.hips_pos)
        np.testing.assert_array_equal(gz.local_rot, a.local_rot)
        np.testing.assert_array_equal(o.local_rot, f.local_rot)
        assert not np.array_equal(f.local_rot, a.local_rot), "the full style must change this model's motion"


@pytest.mark.parametrize("gain", [-1.0, float("nan"), float("inf"), "4"])
def test_style_gain_must_be_a_finite_number_at_least_zero(gain):
    with pytest.raises(ValueError, match="style_gain must be a finite number >= 0"):
        FillOptions(style_gain=gain)


def _world(res):
    return quat.fk(res.local_rot, res.hips_pos, SKELETON.offsets, SKELETON.parents)[0]


@pytest.mark.needs_model
def test_style_strength_blends_the_style_in_and_keeps_the_keys(model, walk_takes, key_request, key_residuals):
    """Half strength moves the joints less far from Auto's motion than the full style, and every fill meets
    its keys exactly."""
    base = [key_request(t, 20, 60) for t in walk_takes[:3]]
    auto = model.fill(base, 30.0)
    for style in ("elderly", "active"):
        half = model.fill([dataclasses.replace(r, style=style, style_strength=0.5) for r in base], 30.0)
        full = model.fill([dataclasses.replace(r, style=style) for r in base], 30.0)
        for a, h_, f, req in zip(auto, half, full, base, strict=False):
            d_half = np.mean(np.linalg.norm(_world(h_) - _world(a), axis=-1))
            d_full = np.mean(np.linalg.norm(_world(f) - _world(a), axis=-1))
            assert 0 < d_half < d_full, f"{style}: half {100 * d_half:.2f} cm, full {100 * d_full:.2f} cm from Auto"
            for res in (h_, f):
                rot_end, pos_end, rot_start, pos_start = key_residuals(res, req)
                assert max(rot_end, rot_start) < 1e-6 and max(pos_end, pos_start) < 1e-9


STYLE_GAP = 60
"""Generated frames of the recogniser test's gaps (keys 61 frames apart: the recogniser sees 62 frames, 2 s)."""
STYLE_STARTS = (10, 100)


@pytest.fixture(scope="module")
def style_gaps(style_walk_takes, key_request):
    """The fixed gaps of the style tests: the first validation walk of each dataset-2 style, two 60-frame gaps
    each -> (recogniser, [(take's style, GapRequest, capture window (local_rot (62, J, 4), hips (62, 3)))])."""
    from training import style_recogniser as sr

    gaps = []
    for take in style_walk_takes:
        q, p = take["std_local_rot"].astype(float), take["std_world_pos"][:, 0].astype(float)
        for s in STYLE_STARTS:
            window = (q[s:s + STYLE_GAP + 2], p[s:s + STYLE_GAP + 2])
            gaps.append((str(take["style"]), key_request(take, s, STYLE_GAP + 1), window))
    return sr.load(), gaps


def _recognised(rec, results, gaps):
    """Style names the recogniser reads in each filled gap (with its two keys)."""
    pairs = list(zip(results, gaps, strict=False))
    q = np.stack([np.concatenate([w[0][:1], r.local_rot, w[0][-1:]]) for r, (_, _, w) in pairs])
    p = np.stack([np.concatenate([w[1][:1], r.hips_pos, w[1][-1:]]) for r, (_, _, w) in pairs])
    return rec.predict_names(q, p, "dataset-2")


@pytest.fixture(scope="module")
def style_verdicts(model, style_gaps, key_residuals):
    """{asked style or 'AUTO': recognised style per gap}, the capture's verdicts under 'capture'; keys checked."""
    rec, gaps = style_gaps
    from training.style_recogniser import PARTS

    out = {"capture": rec.predict_names(np.stack([w[0] for _, _, w in gaps]), np.stack([w[1] for _, _, w in gaps]),
                                        "dataset-2")}
    for style in ("AUTO",) + PARTS["dataset-2"]:
        results = model.fill([dataclasses.replace(r, style=style) for _, r, _ in gaps], 30.0)
        for res, (_, req, _) in zip(results, gaps, strict=False):
            rot_end, pos_end, rot_start, pos_start = key_residuals(res, req)
            assert max(rot_end, rot_start) < 1e-6 and max(pos_end, pos_start) < 1e-9, style
        out[style] = _recognised(rec, results, gaps)
    return out


@pytest.mark.needs_model
def test_the_recogniser_reads_the_captures_style_and_auto_keeps_it(style_gaps, style_verdicts):
    """What a user sees with Auto: on the fixed walk gaps (one take per dataset-2 style) the recogniser names
    the capture's style on at least 80 % of them (the instrument works here), and the gap filled with Auto
    reads as the take's own style on at least half (issue target: >= 50 %)."""
    _, gaps = style_gaps
    own = [s for s, _, _ in gaps]
    capture = np.mean([a == b for a, b in zip(style_verdicts["capture"], own, strict=False)])
    auto = np.mean([a == b for a, b in zip(style_verdicts["AUTO"], own, strict=False)])
    print(f"\ncapture recognised {100 * capture:.0f} %, Auto as the take's own style {100 * auto:.0f} % "
          f"({len(gaps)} gaps)")
    assert capture >= 0.8
    assert auto >= 0.5


@pytest.mark.needs_model
@pytest.mark.xfail(strict=True, reason="the shipped model's style input barely changes the motion: asked styles "
                   "read as asked on about one gap in five (docs/evaluation.md §Style accuracy)")
def test_an_asked_style_reads_as_that_style(style_gaps, style_verdicts):
    """What a user sees when picking a style: on the fixed walk gaps, each of the 7 dataset-2 styles asked for
    is recognised as itself on at least 60 % of the (gap, style) fills (issue target; chance is 14 %)."""
    from training.style_recogniser import PARTS

    _, gaps = style_gaps
    hits = [v == s for s in PARTS["dataset-2"] for v in style_verdicts[s]]
    per_style = {s: np.mean([v == s for v in style_verdicts[s]]) for s in PARTS["dataset-2"]}
    print("\nasked style recognised: " + ", ".join(f"{s} {100 * v:.0f} %" for s, v in per_style.items()) +
          f"; all {100 * np.mean(hits):.0f} % of {len(hits)}")
    assert np.mean(hits) >= 0.6
