"""Retargeting between a user's armature and the canonical skeleton (docs/architecture.md §Retargeting).

Public API (numpy only; the bpy side that fills these is ``phasebetween_addon/rig_io.py``)::

    RigRest(bone_names, parents, rest_matrices, object_matrix, connected=None)
        bone_names   tuple[str, ...]  all bones of the armature, in the order of every (F, B, ...) array
        parents      tuple[int, ...]  parent index per bone, -1 for roots
        rest_matrices (B, 4, 4)       bone.matrix_local (armature space, Blender units, Z up)
        object_matrix (4, 4)          the armature object's matrix_world (moved/rotated/scaled objects work)
        connected    tuple[bool] | None  Bone.use_connect per bone (optional)

    Retargeter(rig_map: rigs.RigMap, rest: RigRest, feet="aligned")   # raises errors.InputError for a bad map
        feet: "aligned" (default): the rig's rest foot and toe bones point like the canonical ones;
              "stance": the rig's rest feet stand flat on its floor, so they are read as the canonical
              skeleton's planted feet (STANCE_PITCH_DEG); the model's planted feet then land flat
              (no effect where reference_kind is "canonical_rest": the training skeleton itself)
        .to_canonical(pose_matrices (F, B, 4, 4)) -> (local_rot (F, J, 4), hips_pos (F, 3))
            pose_matrices: pose_bone.matrix (armature space) of ALL bones, rest.bone_names order.
            local_rot: canonical parent-local rotations (SKELETON order, w-first, unrolled over F);
            hips_pos: canonical Hips world position, internal frame (Y up), metres, canonical proportions.
        .from_canonical(local_rot (F, J, 4), hips_pos (F, 3), reference_pose_matrices=None) -> (F, B, 4, 4)
            armature-space pose matrices.  Mapped bones: the canonical pose (exact inverse of
            to_canonical on them; their keyed location/scale is taken from the reference).  Unmapped
            bones: their own channels (matrix_basis) of the reference pose, carried along by their
            parents, i.e. what Blender shows when their F-curves are left untouched.
            reference_pose_matrices: (F, B, 4, 4) or (B, 4, 4); None = the rest pose.
        .points_to_canonical(p (..., 3) Blender world) -> (..., 3) internal canonical (e.g. a path curve)
        .points_from_canonical(p) -> Blender world
        .armature_points_to_canonical(p (..., 3) armature object space) -> internal canonical
        .scale            canonical metres per Blender world unit (legs standing on the rest ankles)
        .floor_offset     canonical height of Blender's world z = 0 (canonical = from_blender(p) * scale + offset up)
        .mapped_bones     bone indices that from_canonical drives (write F-curves only for these)
        .bone_of_joint    (J,) bone index per canonical joint, -1 = unmapped
        .reference_kind   "canonical_rest" (the rig's rest is the training skeleton's) or "aligned"
        .hips_location_locked  True when the Hips bone is connected to its parent: Blender ignores its
                          location, so written root motion would not show (tell the user to disconnect it)

    basis_from_pose(rest, pose_matrices) -> (F, B, 4, 4) pose_bone.matrix_basis (channels, rest-relative)
    pose_from_basis(rest, basis) -> (F, B, 4, 4) armature-space matrices (Blender's FK, default inherit flags)

How it works.  Blender world vectors v map to the internal frame by ``skeleton.from_blender``
(matrix ``A``).  For a mapped joint j played by bone b, with W_b the bone's world rotation
(object rotation @ pose rotation) the canonical world rotation is ``G_j = A @ W_b @ K_b`` with a
constant ``K_b = (A @ U_b)^T @ C_j``: U_b is the bone's rest world rotation and C_j the world rotation
of joint j in a canonical *reference pose* in which the canonical skeleton stands like the rig's
rest pose:

* if the rig's rest joint positions are the canonical rest pose up to a similarity transform
  (the training skeleton imported from BVH by Blender's importer), the reference pose is that
  rest pose, rotated by the fitted rotation (snapped to the nearest axis permutation within 2 degrees,
  which is what importer axis options make: identity for a default import);
* otherwise every canonical bone (joint -> next joint along its chain, on local +-X) is turned onto
  the rig's bone (head -> head of the next mapped joint), and its twist is set so a per-joint local
  axis (:data:`TWIST_AXES`) points to the rig's forward (spine, arms) or left (legs); forward and
  left come from the rig's rest (hips -> head is up, the hips/shoulders give left).

Unmapped (optional) joints keep their reference rotation relative to their parent.  Positions: the
Hips head, world space, times :attr:`Retargeter.scale`, raised by :attr:`Retargeter.floor_offset`: the
rig's rest ankles map to the canonical planted-ankle height and its rest Hips to the reference pose's
Hips standing on them (:mod:`model_runtime.floor`), so the rig's floor is the model's.  The training
skeleton itself (``canonical_rest``) keeps its own floor at world z = 0.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from . import floor, quat
from .errors import InputError
from .rigs import RigMap
from .skeleton import HIPS, SKELETON, Z_UP_TO_Y_UP, from_blender, to_blender

A = Z_UP_TO_Y_UP
"""Blender world (Z up) -> internal (Y up) rotation matrix."""

CANONICAL_HIP_HEIGHT = float(SKELETON.offsets[HIPS, 1])
"""Hips height of the training skeleton standing (its rest FK hips height), metres."""

CONGRUENT_TOLERANCE = 0.01
"""Max joint distance (fraction of leg length) for a rest pose to count as the canonical rest."""

_J = SKELETON.n_joints
_PRIMARY_CHILD = tuple((SKELETON.children(j) or [-1])[0] for j in range(_J))
_LEG_JOINTS = {n for n in SKELETON.names if n.startswith(("UpperLeg", "LowerLeg", "Foot", "Toes"))}


def _twist_axes() -> dict[str, tuple[tuple[float, float, float], str]]:
    """Per canonical joint: (local axis, rig direction it points to when standing)."""
    out = {}
    for n in SKELETON.names:
        if n == "Hips":
            out[n] = ((0.0, 0.0, 1.0), "forward")
        elif n in _LEG_JOINTS:
            out[n] = ((0.0, 1.0, 0.0), "left")
        elif n.endswith("_L"):
            out[n] = ((0.0, 0.0, 1.0), "forward")
        elif n.endswith("_R"):
            out[n] = ((0.0, 0.0, -1.0), "forward")
        else:  # Spine, Chest, Neck, Head
            out[n] = ((0.0, 1.0, 0.0), "forward")
    return out


TWIST_AXES = _twist_axes()
"""Local axis of each canonical joint that points to the character's forward or left in a standing
pose (checked against the training data by tests/runtime/test_retarget.py)."""

STANCE_PITCH_DEG = {"Foot": 39.6, "Toes": 21.0}
"""How far the canonical Foot (ankle -> Toes joint) and Toes (along its rest offset) point below the floor
while the foot is planted (median over contact frames of the training takes; checked by
tests/runtime/test_retarget_stance.py).  A rig's rest feet, flat on its floor, usually point less steeply
(Mixamo about 30 and 0 degrees), so aligning bone directions would push its toes into the floor."""

FEET_MODES = ("aligned", "stance")

SAME_POINT = 1e-5
"""Bone heads closer than this fraction of the rig's size are one point (Blender stores float32)."""

LEAF_AXIS_MAX_ANGLE = np.radians(60.0)
"""A leaf bone's own axis (head -> tail) is trusted as its direction only within this angle of the
direction its parent continues in (FBX imports often have tails pointing anywhere)."""


@dataclasses.dataclass(frozen=True, eq=False)
class RigRest:
    """Rest data of an armature (see module docstring for shapes and spaces)."""

    bone_names: tuple[str, ...]
    parents: tuple[int, ...]
    rest_matrices: np.ndarray
    object_matrix: np.ndarray
    connected: tuple[bool, ...] | None = None   # Bone.use_connect (connected bones ignore location); None = unknown

    def __post_init__(self):
        names = tuple(self.bone_names)
        parents = tuple(int(p) for p in self.parents)
        rest = np.asarray(self.rest_matrices, dtype=np.float64)
        obj = np.asarray(self.object_matrix, dtype=np.float64)
        B = len(names)
        if len(parents) != B or rest.shape != (B, 4, 4) or obj.shape != (4, 4):
            raise InputError(f"RigRest: {B} bone names, {len(parents)} parents, rest {rest.shape}, "
                             f"object {obj.shape}; expected B parents, (B,4,4) and (4,4)")
        if any(p < -1 or p >= B or p == i for i, p in enumerate(parents)):
            raise InputError("RigRest: parent indices must be -1 or another bone's index")
        if not np.isfinite(rest).all() or not np.isfinite(obj).all() or abs(np.linalg.det(obj[:3, :3])) < 1e-12:
            raise InputError("RigRest: the armature's rest or object matrix is degenerate (zero scale or NaN); "
                             "apply a non-zero scale to the armature object")
        object.__setattr__(self, "bone_names", names)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "rest_matrices", rest)
        object.__setattr__(self, "object_matrix", obj)
        if self.connected is not None:
            conn = tuple(bool(c) for c in self.connected)
            if len(conn) != B:
                raise InputError(f"RigRest: {len(conn)} connected flags for {B} bones")
            object.__setattr__(self, "connected", conn)

    @property
    def order(self) -> tuple[int, ...]:
        """Bone indices with every parent before its children."""
        done, out = set(), []
        pending = list(range(len(self.parents)))
        while pending:
            nxt = []
            for b in pending:
                p = self.parents[b]
                if p < 0 or p in done:
                    done.add(b)
                    out.append(b)
                else:
                    nxt.append(b)
            if len(nxt) == len(pending):
                raise InputError("RigRest: the bone parents form a cycle")
            pending = nxt
        return tuple(out)

    def rest_relative(self) -> np.ndarray:
        """(B, 4, 4): parent rest^-1 @ own rest (own rest for roots)."""
        rel = self.rest_matrices.copy()
        for b, p in enumerate(self.parents):
            if p >= 0:
                rel[b] = np.linalg.inv(self.rest_matrices[p]) @ self.rest_matrices[b]
        return rel


def orthonormal(m: np.ndarray) -> np.ndarray:
    """Nearest proper rotation (polar decomposition) of (..., 3, 3)."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    return u @ vt


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def _frame(d: np.ndarray, r: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Rotation with columns (d, r orthogonalised against d, d x r)."""
    e1 = _unit(d)
    e2 = r - np.dot(r, e1) * e1
    if np.linalg.norm(e2) < 0.1 * np.linalg.norm(r):
        e2 = fallback - np.dot(fallback, e1) * e1
    e2 = _unit(e2)
    return np.stack([e1, e2, np.cross(e1, e2)], axis=-1)


def _with_pitch(d: np.ndarray, up: np.ndarray, degrees: float) -> np.ndarray:
    """d turned in its vertical plane to point ``degrees`` below the floor (d unchanged if it is vertical)."""
    flat = d - np.dot(d, up) * up
    if np.linalg.norm(flat) < 0.1 * np.linalg.norm(d):
        return d
    a = np.radians(degrees)
    return np.cos(a) * _unit(flat) - np.sin(a) * up


def canonical_rest_positions() -> np.ndarray:
    """(J, 3) joint positions of the training skeleton's rest pose (identity rotations), metres."""
    return quat.fk(quat.identity((_J,)), SKELETON.offsets[HIPS], SKELETON.offsets, SKELETON.parents)[0]


def _similarity_fit(X: np.ndarray, Y: np.ndarray):
    """Y ~ s R X + t (Umeyama). Returns s, R, t, max residual."""
    mx, my = X.mean(0), Y.mean(0)
    Xc, Yc = X - mx, Y - my
    cov = Yc.T @ Xc / len(X)
    u, sv, vt = np.linalg.svd(cov)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    R = u @ D @ vt
    s = np.trace(np.diag(sv) @ D) / max((Xc ** 2).sum() / len(X), 1e-12)
    t = my - s * R @ mx
    res = np.linalg.norm(Y - (s * X @ R.T + t), axis=-1).max()
    return s, R, t, res


def _axis_rotations() -> np.ndarray:
    """The 24 proper rotations that permute and flip the coordinate axes (24, 3, 3)."""
    import itertools
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            m[range(3), perm] = signs
            if np.linalg.det(m) > 0:
                out.append(m)
    return np.stack(out)


_AXIS_ROTATIONS = _axis_rotations()
AXIS_SNAP_ANGLE = np.radians(2.0)
"""A fitted rest rotation this close to an axis permutation (what importer axis options make) is snapped to it."""


def _snap_to_axes(R: np.ndarray) -> np.ndarray:
    ang = quat.angle_between(quat.from_matrix(_AXIS_ROTATIONS), quat.from_matrix(R))
    k = int(np.argmin(ang))
    return _AXIS_ROTATIONS[k].copy() if ang[k] < AXIS_SNAP_ANGLE else R


def _standing(C: np.ndarray, pos, leg_c: float) -> "floor.StandingFit":
    """Scale and floor offset that stand the canonical reference pose (world rotations C) on the rig's rest
    ankles (:func:`model_runtime.floor.standing_fit`); a rest pose that does not stand: leg-length scale,
    canonical floor at world z = 0."""
    canon = np.zeros((_J, 3))
    for j, p in enumerate(SKELETON.parents):
        if p >= 0:
            canon[j] = canon[p] + C[p] @ SKELETON.offsets[j]
    ankles = SKELETON.indices(("Foot_L", "Foot_R"))
    canon_rise = float(np.mean([canon[HIPS, 1] - canon[a, 1] for a in ankles]))
    rig_ankle = float(np.mean([pos(n)[1] for n in ("Foot_L", "Foot_R")]))
    leg_u = _leg_length(pos)
    fit = floor.standing_fit(float(pos("Hips")[1]), rig_ankle, leg_u, canon_rise)
    if fit is None:
        leg_canon = _leg_length(lambda n: canon[SKELETON.index(n)])
        fit = floor.StandingFit(leg_canon / leg_u, 0.0)
    return fit


def _leg_length(pos_of) -> float:
    lens = []
    for s in ("L", "R"):
        chain = ["Hips", f"UpperLeg_{s}", f"LowerLeg_{s}", f"Foot_{s}"]
        lens.append(sum(np.linalg.norm(pos_of(b) - pos_of(a)) for a, b in zip(chain[:-1], chain[1:], strict=False)))
    return float(np.mean(lens))


class Retargeter:
    """Converts poses of one armature to canonical poses and back (see module docstring)."""

    def __init__(self, rig_map: RigMap, rest: RigRest, feet: str = "aligned"):
        if feet not in FEET_MODES:
            raise InputError(f"feet must be one of {FEET_MODES}, got {feet!r}")
        self.feet = feet
        if rig_map.missing_required:
            raise InputError(f"The rig map has no bone for {', '.join(rig_map.missing_required)}. "
                             "Map these joints in the PhaseBetween panel (Rig) or choose another preset.")
        index = {n: i for i, n in enumerate(rest.bone_names)}
        absent = sorted({b for b in rig_map.mapped().values() if b not in index})
        if absent:
            raise InputError(f"The rig map names bones the armature does not have: {absent}. "
                             "Run auto-detect again or fix the names in the PhaseBetween panel (Rig).")
        used = [b for b in rig_map.mapped().values()]
        dup = sorted({b for b in used if used.count(b) > 1})
        if dup:
            raise InputError(f"Bones {dup} are mapped to more than one canonical joint; each bone may play one joint.")
        self.rig_map = rig_map
        self.rest = rest
        self.bone_of_joint = np.array([index[rig_map.bones[n]] if rig_map.bones[n] else -1 for n in SKELETON.names])
        self.mapped_bones = tuple(int(b) for b in self.bone_of_joint if b >= 0)
        self._joint_of_bone = {int(b): j for j, b in enumerate(self.bone_of_joint) if b >= 0}
        self._hips_bone = int(self.bone_of_joint[HIPS])
        self.hips_location_locked = bool(rest.connected and rest.connected[self._hips_bone])
        self._order = rest.order
        self._rest_rel = rest.rest_relative()

        W = rest.object_matrix
        self._O, self._O_inv = W, np.linalg.inv(W)
        self._Q = orthonormal(W[:3, :3])                          # object rotation
        rest_world = W @ rest.rest_matrices
        U = self._Q @ orthonormal(rest.rest_matrices[:, :3, :3])   # (B,3,3) rest bone frames, Blender world
        heads = from_blender(rest_world[:, :3, 3])                 # (B,3) internal axes, world units
        axes = from_blender(np.einsum("bij,j->bi", U, [0.0, 1.0, 0.0]))  # head -> tail directions

        C, fit, self.reference_kind = self._reference(heads, axes)
        self.scale, self.floor_offset = fit.scale, fit.offset
        self.reference_world_rot = C                                # (J,3,3) internal
        self._K = np.zeros((_J, 3, 3))
        for j, b in enumerate(self.bone_of_joint):
            if b >= 0:
                self._K[j] = (A @ U[b]).T @ C[j]
        self._hold = np.stack([C[j] if p < 0 else C[p].T @ C[j] for j, p in enumerate(SKELETON.parents)])

    # ---------------------------------------------------------------- reference pose
    def _reference(self, heads: np.ndarray, axes: np.ndarray):
        bj = self.bone_of_joint
        mapped = [j for j in range(_J) if bj[j] >= 0]
        P = {j: heads[bj[j]] for j in mapped}
        canon = canonical_rest_positions()
        leg_c = _leg_length(lambda n: canon[SKELETON.index(n)])

        s, R, _, res = _similarity_fit(canon[mapped], np.stack([P[j] for j in mapped]))
        if s > 0 and res < CONGRUENT_TOLERANCE * leg_c * s:
            R = _snap_to_axes(R)
            return np.broadcast_to(R, (_J, 3, 3)).copy(), floor.StandingFit(1.0 / s, 0.0), "canonical_rest"

        def pos(n):
            return P[SKELETON.index(n)]

        top = next(j for j in SKELETON.indices(("Head", "Neck", "Chest", "Spine")) if j in P)
        up = _unit(P[top] - pos("Hips"))
        left = sum(_unit(pos(f"{c}_L") - pos(f"{c}_R")) for c in ("UpperLeg", "UpperArm"))
        left = _unit(left - np.dot(left, up) * up)
        forward = np.cross(left, up)
        semantic = {"forward": forward, "left": left}
        fallback = {"forward": up, "left": forward}

        C = np.zeros((_J, 3, 3))
        for j in range(_J):                       # parents first
            name = SKELETON.names[j]
            d_user, d_loc = self._direction(j, P, canon, axes)
            if d_user is None:                    # unmapped leaf: straight continuation of its parent
                C[j] = C[SKELETON.parents[j]]
                continue
            part = name.split("_")[0]
            if self.feet == "stance" and part in STANCE_PITCH_DEG:
                d_user = _with_pitch(d_user, up, STANCE_PITCH_DEG[part])
            axis, sem = TWIST_AXES[name]
            F_user = _frame(d_user, semantic[sem], fallback[sem])
            F_loc = _frame(d_loc, np.array(axis), np.array(axis))
            C[j] = F_user @ F_loc.T
        return C, _standing(C, pos, leg_c), "aligned"

    def _direction(self, j: int, P: dict, canon: np.ndarray, axes: np.ndarray):
        """(rig direction, canonical local direction) of joint j's bone in the rest pose."""
        bj = self.bone_of_joint
        a = j
        while a >= 0 and a not in P:
            a = SKELETON.parents[a]
        eps = SAME_POINT * max(float(np.ptp(np.stack(list(P.values())), axis=0).max()), 1e-12)
        c = _PRIMARY_CHILD[j]
        while c >= 0 and (c not in P or (a >= 0 and np.linalg.norm(P[c] - P[a]) < eps)):
            c = _PRIMARY_CHILD[c]   # unmapped, or its head on this one's (a Spine starting at the Hips head)
        if c >= 0 and a >= 0 and np.linalg.norm(P[c] - P[a]) > eps:
            return P[c] - P[a], canon[c] - canon[a]
        if j not in P:
            return None, None
        # leaf (Head, Hand, Toes, or nothing mapped below): continue the parent, or the bone's own axis
        d_loc = SKELETON.offsets[j]
        p = SKELETON.parents[j]
        while p >= 0 and p not in P:
            p = SKELETON.parents[p]
        cont = P[j] - P[p] if p >= 0 else axes[bj[j]]
        own = axes[bj[j]]
        cosang = np.dot(_unit(cont), _unit(own))
        return (own if cosang > np.cos(LEAF_AXIS_MAX_ANGLE) else cont), d_loc

    # ---------------------------------------------------------------- conversions
    def to_canonical(self, pose_matrices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        M = np.asarray(pose_matrices, dtype=np.float64)
        B = len(self.rest.bone_names)
        if M.ndim != 4 or M.shape[1:] != (B, 4, 4):
            raise InputError(f"pose matrices must be (F, {B}, 4, 4) for this armature, got {M.shape}")
        if not np.isfinite(M[:, list(self.mapped_bones)]).all():
            raise InputError("the rig's pose contains NaN or infinite values")
        F = M.shape[0]
        G = np.zeros((F, _J, 3, 3))
        for j, b in enumerate(self.bone_of_joint):
            if b >= 0:
                W = self._Q @ orthonormal(M[:, b, :3, :3])
                G[:, j] = A @ W @ self._K[j]
            else:
                G[:, j] = G[:, SKELETON.parents[j]] @ self._hold[j]
        world_rot = quat.from_matrix(G)
        local = quat.unroll(quat.ik_local(world_rot, SKELETON.parents), axis=0)
        head = M[:, self._hips_bone, :, 3] @ self._O.T
        hips = self.points_to_canonical(head[:, :3])
        return local, hips

    def from_canonical(self, local_rot: np.ndarray, hips_pos: np.ndarray,
                       reference_pose_matrices: np.ndarray | None = None) -> np.ndarray:
        local_rot = np.asarray(local_rot, dtype=np.float64)
        hips_pos = np.asarray(hips_pos, dtype=np.float64)
        if local_rot.ndim != 3 or local_rot.shape[1:] != (_J, 4) or hips_pos.shape != (local_rot.shape[0], 3):
            raise InputError(f"expected local_rot (F, {_J}, 4) and hips_pos (F, 3), "
                             f"got {local_rot.shape}, {hips_pos.shape}")
        if not (np.isfinite(local_rot).all() and np.isfinite(hips_pos).all()):
            raise InputError("canonical pose contains NaN or infinite values")
        F, B = local_rot.shape[0], len(self.rest.bone_names)
        if reference_pose_matrices is None:
            ref = np.broadcast_to(self.rest.rest_matrices, (F, B, 4, 4))
        else:
            ref = np.asarray(reference_pose_matrices, dtype=np.float64)
            if ref.shape == (B, 4, 4):
                ref = np.broadcast_to(ref, (F, B, 4, 4))
            if ref.shape != (F, B, 4, 4):
                raise InputError(f"reference pose must be ({F}, {B}, 4, 4) or ({B}, 4, 4), got {ref.shape}")
        basis_ref = basis_from_pose(self.rest, ref)
        _, world_rot = quat.fk(quat.normalize(local_rot), np.zeros((F, 3)), SKELETON.offsets, SKELETON.parents)
        G = quat.to_matrix(world_rot)                            # (F,J,3,3)
        hips_arm = np.concatenate([self.points_from_canonical(hips_pos), np.ones((F, 1))], -1) @ self._O_inv.T

        out = np.zeros((F, B, 4, 4))
        for b in self._order:
            p = self.rest.parents[b]
            parent_m = out[:, p] if p >= 0 else None
            chain = np.broadcast_to(self._rest_rel[b], (F, 4, 4)) if p < 0 else parent_m @ self._rest_rel[b]
            j = self._joint_of_bone.get(b)
            if j is None:
                out[:, b] = chain @ basis_ref[:, b]
                continue
            R = self._Q.T @ A.T @ G[:, j] @ self._K[j].T       # armature-space rotation
            scale = np.linalg.norm(ref[:, b, :3, :3], axis=-2)   # keep the reference's bone scale
            out[:, b, :3, :3] = R * scale[:, None, :]
            out[:, b, 3, 3] = 1.0
            if b == self._hips_bone:
                out[:, b, :, 3] = hips_arm
            else:
                out[:, b, :, 3] = np.einsum("fij,fj->fi", chain, basis_ref[:, b, :, 3])
        return out

    def points_to_canonical(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) Blender world positions -> internal canonical positions (metres, canonical proportions)."""
        return from_blender(np.asarray(points, dtype=np.float64)) * self.scale + self._lift

    def points_from_canonical(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) internal canonical positions -> Blender world positions."""
        return to_blender((np.asarray(points, dtype=np.float64) - self._lift) / self.scale)

    def height_to_canonical(self, z: float | None) -> float | None:
        """A Blender world height (Z, e.g. the user's floor) -> the canonical height (Y, m); None stays None."""
        if z is None:
            return None
        return float(self.points_to_canonical(np.array([0.0, 0.0, float(z)]))[1])

    @property
    def _lift(self) -> np.ndarray:
        return np.array([0.0, self.floor_offset, 0.0])

    def armature_points_to_canonical(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) positions in the armature object's space -> internal canonical positions."""
        p = np.asarray(points, dtype=np.float64)
        return self.points_to_canonical(p @ self._O[:3, :3].T + self._O[:3, 3])


def basis_from_pose(rest: RigRest, pose_matrices: np.ndarray) -> np.ndarray:
    """Armature-space pose matrices (F, B, 4, 4) -> pose_bone.matrix_basis (F, B, 4, 4).

    Inverse of :func:`pose_from_basis` (default inherit flags: rotation, scale, local location).
    """
    M = np.asarray(pose_matrices, dtype=np.float64)
    rel = rest.rest_relative()
    out = np.empty_like(M)
    for b, p in enumerate(rest.parents):
        chain = rel[b] if p < 0 else M[:, p] @ rel[b]
        out[:, b] = np.linalg.inv(chain) @ M[:, b]
    return out


def pose_from_basis(rest: RigRest, basis: np.ndarray) -> np.ndarray:
    """pose_bone.matrix_basis (F, B, 4, 4) -> armature-space pose matrices, Blender's FK."""
    Bm = np.asarray(basis, dtype=np.float64)
    rel = rest.rest_relative()
    out = np.empty_like(Bm)
    for b in rest.order:
        p = rest.parents[b]
        out[:, b] = (rel[b] if p < 0 else out[:, p] @ rel[b]) @ Bm[:, b]
    return out
