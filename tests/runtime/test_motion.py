"""Canonical motion from BVH: facing, contacts, mirroring (model_runtime.motion)."""
import pathlib

import numpy as np
import pytest

from model_runtime import motion, quat
from model_runtime.skeleton import SKELETON
from training import bvh

FIX = pathlib.Path(__file__).resolve().parents[1] / "fixtures"


@pytest.fixture(scope="module")
def walk():
    return motion.from_bvh(bvh.read_bvh(FIX / "walk.bvh"))


def test_facing_points_where_the_walk_goes(walk):
    travel = walk.root_pos[-1] - walk.root_pos[0]
    fwd = quat.rotate(walk.root_rot, np.array([0.0, 0.0, 1.0])).mean(0)
    cos = travel @ fwd / np.linalg.norm(travel) / np.linalg.norm(fwd)
    assert cos > 0.95


def test_root_is_on_the_ground_and_yaw_only(walk):
    assert np.allclose(walk.root_pos[:, 1], 0.0)
    up = quat.rotate(walk.root_rot, np.array([0.0, 1.0, 0.0]))
    assert np.allclose(up, [0.0, 1.0, 0.0], atol=1e-6)


def test_feet_alternate_contacts_on_a_walk(walk):
    feet = [SKELETON.contact_joints.index(SKELETON.index(n)) for n in ("Foot_L", "Foot_R")]
    c = walk.contacts[:, feet]
    assert 0.2 < c.mean() < 0.9
    assert (c[:, 0] != c[:, 1]).mean() > 0.2          # not always both down
    assert walk.contacts[:, SKELETON.contact_joints.index(SKELETON.index("Hand_L"))].max() == 0


def test_mirror_twice_is_identity(walk):
    twice = motion.mirror(motion.mirror(walk))
    assert np.abs(twice.world_pos - walk.world_pos).max() < 1e-9
    dots = np.abs(np.sum(twice.world_rot * walk.world_rot, axis=-1))
    assert np.abs(dots - 1.0).max() < 1e-9
    assert np.array_equal(twice.contacts, walk.contacts)


def test_mirror_swaps_sides_and_is_consistent_with_fk(walk):
    m = motion.mirror(walk)
    hl, hr = SKELETON.index("Hand_L"), SKELETON.index("Hand_R")
    assert np.allclose(m.world_pos[:, hl], walk.world_pos[:, hr] * [-1, 1, 1])
    # the mirrored rotations drive the skeleton's own rest offsets to the mirrored positions
    wp, _ = quat.fk(m.local_rot, m.world_pos[:, 0], SKELETON.offsets, SKELETON.parents)
    assert np.abs(wp - m.world_pos).max() < 2e-3      # offsets of the file vs the canonical ones differ < 2 mm


def test_mirrored_local_rotations_look_like_the_other_side(walk):
    """The local-axis flips are chosen so a mirrored left limb moves like the real right limb."""
    m = motion.mirror(walk)
    for name in ("UpperArm_L", "LowerLeg_L", "Foot_L", "Spine"):
        j = SKELETON.index(name)
        a = quat.normalize(quat.hemisphere(m.local_rot[:, j]).mean(0))
        b = quat.normalize(quat.hemisphere(walk.local_rot[:, j]).mean(0))
        assert np.degrees(quat.angle_between(a, b)) < 30.0, name


def test_align_flips_only_quaternions_in_the_other_hemisphere():
    rng = np.random.default_rng(3)
    q = quat.normalize(rng.normal(size=(64, 4)))
    ref = quat.normalize(rng.normal(size=(64, 4)))
    out = quat.align(q, ref)
    assert np.all(np.sum(out * ref, -1) >= 0.0)
    flipped = np.sum(q * ref, -1) < 0
    np.testing.assert_array_equal(out[flipped], -q[flipped])
    np.testing.assert_array_equal(out[~flipped], q[~flipped])
    assert 0 < flipped.sum() < len(q)
