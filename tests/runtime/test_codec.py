"""The fast runtime codec and kinematics give the same numbers as features.py and quat.py."""
from __future__ import annotations

import numpy as np

from model_runtime import codec, features, kinematics, quat
from model_runtime.skeleton import SKELETON
from tests import reference_decoding

RNG = np.random.default_rng(7)
J = SKELETON.n_joints


def yaw_from_local(f: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Yaw-frame vectors v (..., 3) with forward f (..., 3) to world: the inverse of kinematics.yaw_to_local."""
    fx, fz = f[..., 0:1], f[..., 2:3]
    vx, vy, vz = v[..., 0:1], v[..., 1:2], v[..., 2:3]
    return np.concatenate([fz * vx + fx * vz, vy, fz * vz - fx * vx], axis=-1)


def forward_of(yaw_q: np.ndarray) -> np.ndarray:
    """Yaw quaternions (..., 4) -> forward vectors (..., 3)."""
    return kinematics.horizontal_unit(quat.rotate(yaw_q, np.broadcast_to([0.0, 0.0, 1.0], yaw_q.shape[:-1] + (3,))))


def world_from_local(local_R: np.ndarray) -> np.ndarray:
    """World rotation matrices from parent-local ones (..., J, 3, 3), joint by joint: the inverse of
    kinematics.local_from_world."""
    out = np.empty_like(local_R)
    out[..., 0, :, :] = local_R[..., 0, :, :]
    for j in range(1, local_R.shape[-3]):
        out[..., j, :, :] = out[..., SKELETON.parents[j], :, :] @ local_R[..., j, :, :]
    return out


XZ = np.array([1.0, 0.0, 1.0])


def decode_root(Y, root_pos, M_root, goal_pos, M_goal):
    """codec.decode_roots on raw outputs Y: ego (in E) and goal (in G), each (B, 3, 3) = world (pos (y=0),
    fwd (unnormalised), vel)."""
    w = codec.decode_roots(codec.OutputReader(len(Y)).load(Y), np.stack([M_root, M_goal], 1),
                           np.stack([root_pos, goal_pos], 1) * XZ)
    return w[:, 0], w[:, 1]


def next_offsets(next_pos, goal_pos, target_pos):
    """codec.decode_next's offsets: the keys at the frame's position (y = 0), the joints at next_pos (ego) and
    target_pos (goal)."""
    off = np.empty((len(next_pos), 2, codec.NEXT_POS.stop, 3))
    off[:, 0, codec.KEY_POS] = (next_pos * XZ)[:, None]
    off[:, 0, codec.JOINT_POS] = next_pos[:, None]
    off[:, 1, codec.KEY_POS] = (goal_pos * XZ)[:, None]
    off[:, 1, codec.JOINT_POS] = target_pos
    return off


def decode_traj(Y, next_pos, M_next, goal_pos, M_goal):
    """codec.decode_next's future keys 1..6: ego (in N) and goal (in G), each (B, 6, 3, 3) = world (pos, unit fwd,
    vel)."""
    w = codec.decode_next(codec.OutputReader(len(Y)).load(Y), np.stack([M_next, M_goal], 1),
                          next_offsets(next_pos, goal_pos, np.zeros((len(Y), J, 3))))
    keys = np.stack([w[:, :, codec.KEY_POS], w[:, :, codec.KEY_FWD], w[:, :, codec.KEY_VEL]], 3)
    return keys[:, 0], keys[:, 1]


def decode_pose(Y, next_pos, M_next, M_goal, target_pos):
    """codec.decode_next's next pose: ego (in N) and goal (in the semi-joint frames H_b), each (B, 4, J, 3) = world
    (pos, unit fwd, unit up, vel)."""
    w = codec.decode_next(codec.OutputReader(len(Y)).load(Y), np.stack([M_next, M_goal], 1),
                          next_offsets(next_pos, next_pos, target_pos))
    pose = np.stack([w[:, :, codec.JOINT_POS], w[:, :, codec.JOINT_FWD], w[:, :, codec.JOINT_UP],
                     w[:, :, codec.JOINT_VEL]], 2)
    return pose[:, 0], pose[:, 1]


def _q(*shape):
    return quat.normalize(RNG.normal(size=shape + (4,)))


def _yaw(B):
    f = kinematics.horizontal_unit(RNG.normal(size=(B, 3)))
    return f, quat.yaw_from_forward(f)


def test_yaw_frame_matches_quaternion_rotation():
    f, q = _yaw(5)
    v = RNG.normal(size=(5, 3))
    np.testing.assert_allclose(kinematics.yaw_to_local(f, v), quat.inv_rotate(q, v), atol=1e-12)
    np.testing.assert_allclose(yaw_from_local(f, v), quat.rotate(q, v), atol=1e-12)
    np.testing.assert_allclose(forward_of(q), f, atol=1e-12)


def test_look_matrix_matches_from_xform_axes():
    fwd, up = RNG.normal(size=(50, 3)), RNG.normal(size=(50, 3))
    up[0] = fwd[0] * 2.0                      # degenerate: up parallel to forward
    np.testing.assert_allclose(kinematics.look_matrix(fwd, up), quat.to_matrix(quat.from_xform_axes(fwd, up)),
                               atol=1e-9)


def test_fk_and_local_matrices_match_quat():
    local = _q(3, J)
    hips = RNG.normal(size=(3, 3))
    wp, wr = quat.fk(local, hips, SKELETON.offsets, SKELETON.parents)
    R = quat.to_matrix(wr)
    np.testing.assert_allclose(kinematics.fk_positions(R, hips), wp, atol=1e-12)
    np.testing.assert_allclose(kinematics.local_from_world(R), quat.to_matrix(local), atol=1e-12)
    np.testing.assert_allclose(world_from_local(quat.to_matrix(local)), R, atol=1e-12)


def test_slerp_dir_is_spherical():
    a = np.array([1.0, 0.0, 0.0])
    b = np.array([0.0, 1.0, 0.0])
    for t in (0.0, 0.25, 0.5, 1.0):
        np.testing.assert_allclose(kinematics.slerp_dir(a, b, t), [np.cos(t * np.pi / 2), np.sin(t * np.pi / 2), 0],
                                   atol=1e-12)


def test_yaw_matrix_matches_yaw_quaternion():
    f, q = _yaw(6)
    np.testing.assert_allclose(codec.yaw_matrix(f), quat.to_matrix(q), atol=1e-12)


def test_encode_input_matches_features():
    B = 4
    ef, er = _yaw(B)
    gf, gr = _yaw(B)
    wr, tr_ = _q(B, J), _q(B, J)
    traj_pos, traj_fwd, traj_vel = (RNG.normal(size=(B, 13, 3)) for _ in range(3))
    kw = dict(root_pos=RNG.normal(size=(B, 3)), goal_pos=RNG.normal(size=(B, 3)), time_to_target=RNG.uniform(0, 2, B),
              style=np.eye(len(features.STYLES))[:B], pos=RNG.normal(size=(B, J, 3)), vel=RNG.normal(size=(B, J, 3)),
              target_pos=RNG.normal(size=(B, J, 3)), contacts=RNG.uniform(size=(B, 7, 5)),
              phase=RNG.normal(size=(B, 13, features.PHASE_CHANNELS, 2)))
    ref = features.encode_input(root_rot=er, goal_rot=gr, rot=wr, target_rot=tr_, traj_pos=traj_pos,
                                traj_fwd=traj_fwd, traj_vel=traj_vel, **kw)
    tf, tu = features.axes(tr_)
    w = codec.InputWriter(B + 3)
    got = w.encode(B, M_root=codec.yaw_matrix(ef), M_goal=codec.yaw_matrix(gf), R=quat.to_matrix(wr),
                   target_fwd=tf, target_up=tu, traj=np.concatenate([traj_pos, traj_fwd, traj_vel], -1), **kw)
    np.testing.assert_allclose(got, ref, atol=2e-6)
    assert np.shares_memory(w.state, w.X) and np.shares_memory(w.traj, w.X), "slots must be written in place"


def test_decoders_match_features():
    B = 3
    Y = RNG.normal(size=(B, features.OUTPUT.size)).astype(np.float32)
    (ef, er), (gf, gr), (nf, nr) = _yaw(B), _yaw(B), _yaw(B)
    Me, Mg, Mn = codec.yaw_matrix(ef), codec.yaw_matrix(gf), codec.yaw_matrix(nf)
    ep, gp, npos = RNG.normal(size=(B, 3)), RNG.normal(size=(B, 3)), RNG.normal(size=(B, 3))
    ep[:, 1] = gp[:, 1] = npos[:, 1] = 0.0          # root frames sit on the ground
    tp = RNG.normal(size=(B, J, 3))
    ref = reference_decoding.decode_root(Y, root_pos=ep, root_rot=er, goal_pos=gp, goal_rot=gr)
    for mine, key in zip(decode_root(Y, ep, Me, gp, Mg), ("ego", "goal"), strict=False):
        p, r, v = ref[key]
        np.testing.assert_allclose(mine[:, 0], p, atol=1e-6)
        np.testing.assert_allclose(kinematics.horizontal_unit(mine[:, 1]), forward_of(r), atol=1e-6)
        np.testing.assert_allclose(mine[:, 2], v, atol=1e-6)
    ref = reference_decoding.decode_traj(Y, next_root_pos=npos, next_root_rot=nr, goal_pos=gp, goal_rot=gr)
    for mine, key in zip(decode_traj(Y, npos, Mn, gp, Mg), ("ego", "goal"), strict=False):
        for i, b in enumerate(ref[key]):
            np.testing.assert_allclose(mine[:, :, i], b, atol=1e-6)
    ref = reference_decoding.decode_pose(Y, next_root_pos=npos, next_root_rot=nr, goal_rot=gr, target_pos=tp)
    for mine, key in zip(decode_pose(Y, npos, Mn, Mg, tp), ("ego", "goal"), strict=False):
        for i, b in enumerate(ref[key]):
            np.testing.assert_allclose(mine[:, i], b, atol=1e-6)


def test_block_refuses_non_adjacent_slots():
    import pytest
    with pytest.raises(ValueError):
        codec.block(features.INPUT, ("state.pos", "target.pos"))


def test_encode_does_not_modify_its_inputs():
    B = 2
    buf = RNG.normal(size=(B, 61, 9))
    keep = buf.copy()
    f, _ = _yaw(B)
    w = codec.InputWriter(B)
    w.encode(B, root_pos=RNG.normal(size=(B, 3)), M_root=codec.yaw_matrix(f), goal_pos=RNG.normal(size=(B, 3)),
             M_goal=codec.yaw_matrix(f), traj=buf[:, ::5], time_to_target=np.ones(B),
             style=np.zeros((B, len(features.STYLES))), pos=np.zeros((B, J, 3)), R=np.zeros((B, J, 3, 3)),
             vel=np.zeros((B, J, 3)), target_pos=np.zeros((B, J, 3)), target_fwd=np.zeros((B, J, 3)),
             target_up=np.zeros((B, J, 3)), contacts=np.zeros((B, 7, 5)),
             phase=np.zeros((B, 13, features.PHASE_CHANNELS, 2)))
    np.testing.assert_array_equal(buf, keep)
