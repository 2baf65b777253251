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
    from model_runtime.types import FillOptions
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


def test_style_reaches_the_network_as_one_hot(tiny, walk_takes, key_request):
    for style, want in (("AUTO", np.zeros(len(tiny.styles))), (tiny.styles[2], np.eye(len(tiny.styles))[2])):
        req = key_request(walk_takes[0], 40, 10, style=style)
        setup = build_setup(validate(req, 0, 30.0, tiny.styles, tiny.max_gap_s), tiny.styles)
        seen = []
        rollout(lambda X: (seen.append(X.copy()), tiny.session.run(X))[1], [setup])
        for X in seen:
            np.testing.assert_array_equal(INPUT.get(X, "style")[0, 0], want)


def _world(res):
    return quat.fk(res.local_rot, res.hips_pos, SKELETON.offsets, SKELETON.parents)[0]


@pytest.mark.needs_model
def test_style_changes_the_motion_measurably_and_auto_works(model, walk_takes, key_request, key_residuals):
    """On the same keys, each style moves the joints by more than 1 cm on average (mean over frames and
    joints) relative to every other style, and AUTO gives a motion that meets the keys.

    AUTO is not compared: it lets the model infer the style from the keys, so it may legitimately come
    out close to one of the styles (on an 'active' walk it lands within 0.7 cm of 'feminine')."""
    base = [key_request(t, 20, 60) for t in walk_takes[:3]]
    styles = ("AUTO",) + model.styles
    out = {s: model.fill([dataclasses.replace(r, style=s) for r in base], 30.0) for s in styles}
    for res, req in zip(out["AUTO"], base):
        rot_end, pos_end, rot_start, pos_start = key_residuals(res, req)
        assert max(rot_end, rot_start) < 1e-6 and max(pos_end, pos_start) < 1e-9
        assert np.all(np.isfinite(res.local_rot))
    weak, nearest = [], []
    for s in model.styles:
        diffs = [np.mean(np.linalg.norm(_world(a) - _world(b), axis=-1))
                 for other in model.styles if other != s for a, b in zip(out[s], out[other])]
        nearest.append(np.min(diffs))
        if np.min(diffs) > 0.01:
            continue
        weak.append(f"{s}: nearest other style differs by {100 * np.min(diffs):.2f} cm on average")
    print(f"\nnearest other style: at least {100 * min(nearest):.2f} cm on average")
    assert not weak, "\n".join(weak)
