"""Retargeter(feet="stance"): a rig's rest feet, flat on its floor, are read as the canonical planted feet.

The canonical foot (ankle -> Toes joint) and toes point STANCE_PITCH_DEG below the floor while planted in the
training takes; a Mixamo-style rig's rest foot points about 30 degrees down and its toes level.  Aligning bone
directions (feet="aligned") would show every planted canonical foot on the rig toe-down, toes in the floor.
"""
from __future__ import annotations

import numpy as np
import pytest

from model_runtime import motion, quat, rigs
from model_runtime.errors import InputError
from model_runtime.retarget import STANCE_PITCH_DEG, Retargeter, RigRest
from model_runtime.skeleton import SKELETON
from training import bvh
from tests.runtime.rig_fixtures import FIXTURES, MIXAMO_TPOSE, imported_bvh_rig, load_fixture, make_rest

TAKES = ("walk.bvh", "run.bvh", "wave.bvh")   # real training takes


def _pitch_down(d: np.ndarray, up_axis: int) -> np.ndarray:
    """Degrees below the floor of direction vectors (..., 3)."""
    flat = np.delete(d, up_axis, axis=-1)
    return np.degrees(np.arctan2(-d[..., up_axis], np.linalg.norm(flat, axis=-1)))


def _planted(take: str):
    """(local_rot (F, J, 4), hips (F, 3), {side: contact mask (F,)}) of a fixture take."""
    m = motion.from_bvh(bvh.read_bvh(FIXTURES / take))
    masks = {s: m.contacts[:, list(SKELETON.contact_joints).index(SKELETON.index(f"Foot_{s}"))] > 0.5 for s in "LR"}
    return m, masks


def test_stance_pitches_are_the_training_takes_medians():
    foot, toes = [], []
    for take in TAKES:
        m, masks = _planted(take)
        for s, c in masks.items():
            f, t = SKELETON.index(f"Foot_{s}"), SKELETON.index(f"Toes_{s}")
            foot.append(_pitch_down(m.world_pos[c, t] - m.world_pos[c, f], 1))
            along = SKELETON.offsets[t] / np.linalg.norm(SKELETON.offsets[t])
            toes.append(_pitch_down(quat.rotate(m.world_rot[c, t], np.broadcast_to(along, (c.sum(), 3))), 1))
    assert np.median(np.concatenate(foot)) == pytest.approx(STANCE_PITCH_DEG["Foot"], abs=1.0)
    assert np.median(np.concatenate(toes)) == pytest.approx(STANCE_PITCH_DEG["Toes"], abs=2.5)


def _mixamo():
    names, parents, rest = make_rest(MIXAMO_TPOSE, np.random.default_rng(5).uniform(-3, 3, len(MIXAMO_TPOSE)))
    return RigRest(names, parents, rest, np.eye(4)), rigs.detect(names)


def _rig_pitches(rt: Retargeter, pose: np.ndarray, side: str):
    """Pitch below the floor (degrees) of the rig's foot (head -> toe head) and toe bone (own axis)."""
    foot = rt.bone_of_joint[SKELETON.index(f"Foot_{side}")]
    toe = rt.bone_of_joint[SKELETON.index(f"Toes_{side}")]
    return (_pitch_down(pose[..., toe, :3, 3] - pose[..., foot, :3, 3], 2),
            _pitch_down(pose[..., toe, :3, 1], 2))


def test_planted_canonical_feet_land_flat_on_the_rig():
    rr, rm = _mixamo()
    rest_foot, rest_toe = _rig_pitches(Retargeter(rm, rr), rr.rest_matrices, "L")
    assert 25 < rest_foot < 35 and abs(rest_toe) < 1
    m, masks = _planted("walk.bvh")
    for feet, expect_flat in (("stance", True), ("aligned", False)):
        rt = Retargeter(rm, rr, feet=feet)
        pose = rt.from_canonical(m.local_rot, m.world_pos[:, 0])
        for s, c in masks.items():
            foot, toe = _rig_pitches(rt, pose[c], s)
            err_foot, err_toe = np.median(foot) - rest_foot, np.median(toe) - rest_toe
            if expect_flat:   # within the takes' own left/right spread (toes: 18.7 to 23 degrees)
                assert abs(err_foot) < 3.0 and abs(err_toe) < 5.0, (s, err_foot, err_toe)
            else:
                assert err_foot > 7.0 and err_toe > 15.0, (s, err_foot, err_toe)
        # both modes still read back exactly what they write
        local, hips = rt.to_canonical(pose)
        assert quat.angle_between(local, m.local_rot).max() < 1e-6
        np.testing.assert_allclose(hips, m.world_pos[:, 0], atol=1e-9)


def test_stance_keeps_every_other_joint_and_the_training_skeleton():
    rr, rm = _mixamo()
    a, s = Retargeter(rm, rr), Retargeter(rm, rr, feet="stance")
    feet = {SKELETON.index(f"{p}_{side}") for p in ("Foot", "Toes") for side in "LR"}
    for j in range(SKELETON.n_joints):
        same = np.allclose(a.reference_world_rot[j], s.reference_world_rot[j], atol=1e-12)
        assert same == (j not in feet), SKELETON.names[j]
    assert a.scale == s.scale
    names, parents, rest = imported_bvh_rig(load_fixture("walk.bvh"))
    bvh_rest, bvh_map = RigRest(names, parents, rest, np.eye(4)), rigs.detect(names)
    a, s = Retargeter(bvh_map, bvh_rest), Retargeter(bvh_map, bvh_rest, feet="stance")
    assert s.reference_kind == "canonical_rest"
    np.testing.assert_array_equal(a.reference_world_rot, s.reference_world_rot)
    with pytest.raises(InputError, match="feet must be one of"):
        Retargeter(rm, rr, feet="flat")
