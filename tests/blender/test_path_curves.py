"""A path curve picked in the panel steers the root during the gap.

Rules: docs/features.md §Path blend tau and model_runtime/path.py.

The curve object (Bezier or NURBS, itself moved/rotated/scaled) is sampled in world space by arc length,
laid on the floor and bent so it runs from the first key's root to the second key's (hips projected on the
floor): a curve shorter, longer, beside or drawn backwards is stretched/squeezed/shifted onto the keys.
At Path Blend 0 the curve is ignored (bit-identical result).  With the trained model at Path Blend 1 the
baked root follows the curve within 10 cm (``needs_model``).
"""
from __future__ import annotations

import math

import bpy
import numpy as np
import pytest
from mathutils import Matrix

from tests.blender import addon_helpers as h
from tests.blender import rig_builders as rb

FOLLOW_TOLERANCE = 0.10   # m: baked root to the path, at Path Blend 1 with the trained model
CURVE_TRANSFORM = Matrix.LocRotScale((3.0, -2.0, 0.7), Matrix.Rotation(1.1, 3, "Z") @ Matrix.Rotation(0.4, 3, "X"),
                                     (1.6, 1.6, 1.6))
"""The curve objects are moved, rotated (also out of the floor plane) and scaled; their points are placed
through the inverse so the world curve is the one the test means."""


@pytest.fixture()
def mixamo(addon):
    return rb.keyed_mixamo()


def floor_z(ob) -> float:
    """World height of the rig's floor: where the retargeter puts the model's floor (canonical y = 0)."""
    from phasebetween_addon import rig_io

    return float(rig_io.make_retargeter(ob).points_from_canonical(np.zeros(3))[2])


def key_roots(ob) -> np.ndarray:
    """(2, 3) world hips at the two keys, projected on the floor."""
    out = []
    for f in (rb.KEY_A, rb.KEY_B):
        bpy.context.scene.frame_set(f)
        p = rb.bone_points(ob, [rb.PREFIX + "Hips"])[0, 0]
        out.append((p[0], p[1], floor_z(ob)))
    bpy.context.scene.frame_set(rb.KEY_A)
    return np.array(out)


def _curve_object(name, kind, world_points, transform=CURVE_TRANSFORM):
    data = bpy.data.curves.new(name, "CURVE")
    data.dimensions = "3D"
    data.resolution_u = 32
    inv = np.array(transform.inverted())
    local = np.asarray(world_points, float) @ inv[:3, :3].T + inv[:3, 3]
    spline = data.splines.new(kind)
    if kind == "BEZIER":
        spline.bezier_points.add(len(local) - 1)
        for bp, co in zip(spline.bezier_points, local, strict=False):
            bp.co = co
            bp.handle_left_type = bp.handle_right_type = "AUTO"
    else:
        spline.points.add(len(local) - 1)
        for p, co in zip(spline.points, local, strict=False):
            p.co = (*co, 1.0)
        spline.order_u = 4
        spline.use_endpoint_u = True
    ob = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(ob)
    ob.matrix_world = transform
    bpy.context.view_layer.update()
    return ob


def _blender_curve_world(curve) -> np.ndarray:
    """The curve as Blender evaluates it (depsgraph mesh, resolution 32 per segment), world space."""
    ev = curve.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ev.to_mesh()
    co = np.array([tuple(v.co) for v in mesh.vertices], float)
    ev.to_mesh_clear()
    M = np.array(curve.matrix_world)
    return co @ M[:3, :3].T + M[:3, 3]


def _clamped_bspline(ctrl: np.ndarray, order: int = 4, n: int = 2000) -> np.ndarray:
    """Open uniform (endpoint) B-spline through the first and last of (P, 3) control points, numpy only."""
    P = len(ctrl)
    inner = P - order
    knots = np.concatenate([np.zeros(order), np.arange(1, inner + 1) / (inner + 1), np.ones(order)])
    t = np.linspace(0.0, 1.0 - 1e-12, n)
    basis = ((knots[:-1, None] <= t) & (t < knots[1:, None])).astype(float)
    for k in range(2, order + 1):
        new = np.zeros((len(knots) - k, n))
        for i in range(len(knots) - k):
            a = knots[i + k - 1] - knots[i]
            b = knots[i + k] - knots[i + 1]
            if a > 0:
                new[i] += (t - knots[i]) / a * basis[i]
            if b > 0:
                new[i] += (knots[i + k] - t) / b * basis[i + 1]
        basis = new
    out = basis.T @ ctrl
    out[-1] = ctrl[-1]
    return out


def _distance_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """(N,) distance of (N, 3) points to the (M, 3) polyline."""
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("nmk,mk->nm", points[:, None] - a, ab) / np.maximum((ab ** 2).sum(-1), 1e-18), 0, 1)
    closest = a + t[..., None] * ab
    return np.linalg.norm(points[:, None] - closest, axis=-1).min(axis=1)


def _flat(p, z=0.0):
    q = np.array(p, float)
    q[..., 2] = z
    return q


def _request_path_world(ob, request) -> np.ndarray:
    from phasebetween_addon import rig_io

    return rig_io.make_retargeter(ob).points_from_canonical(request.path)


def _run(ob, model, model_path, curve, tau):
    s = ob.phasebetween
    s.path, s.tau = curve, tau
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(ob, model_path=model_path) == {"FINISHED"}
    return calls[0][0][0]


def _bend(roots, sideways=0.5):
    """World points of a curve from the start root to the target root bulging ``sideways`` m to the rig's left."""
    a, b = roots
    side = np.array([1.0, 0.0, 0.0])
    return np.array([a, a + (b - a) * 0.3 + side * sideways, a + (b - a) * 0.7 + side * sideways, b])


@pytest.mark.parametrize("kind", ["BEZIER", "NURBS"])
def test_curve_is_sampled_in_world_space_by_arc_length(mixamo, model, tiny_model, kind):
    roots = key_roots(mixamo)
    ctrl = _bend(roots)
    curve = _curve_object("Walkway", kind, ctrl)
    request = _run(mixamo, model, tiny_model, curve, 1.0)
    path = _request_path_world(mixamo, request)
    np.testing.assert_allclose(path[[0, -1]], roots, atol=1e-6)       # runs from root to root, on the floor
    assert np.abs(path[:, 2] - roots[0, 2]).max() < 1e-9
    spacing = np.linalg.norm(np.diff(path, axis=0), axis=-1)
    assert spacing.std() / spacing.mean() < 0.01                       # even arc length
    blender = _flat(_blender_curve_world(curve), roots[0, 2])
    np.testing.assert_allclose(blender[[0, -1]], roots, atol=1e-5)     # the test's curve really ends on the roots
    assert _distance_to_polyline(path, blender).max() < 2e-3
    exact = _flat(_clamped_bspline(ctrl), roots[0, 2]) if kind == "NURBS" else None
    if exact is not None:
        assert _distance_to_polyline(path, exact).max() < 2e-3
    straight = _distance_to_polyline(path, roots)
    assert straight.max() > 0.3                                        # the bend is kept


@pytest.mark.parametrize("case", ["shorter", "longer", "beside", "backwards"])
def test_curve_not_matching_the_keys_is_bent_onto_their_roots(mixamo, model, tiny_model, case):
    """The documented rule: the ends land on the two key roots, a straight curve stays straight."""
    a, b = key_roots(mixamo)
    ahead = (b - a) / np.linalg.norm(b - a)
    ends = {"shorter": (a, a + 0.75 * ahead), "longer": (a - 0.5 * ahead, a + 3.0 * ahead),
            "beside": (a + (0.6, 0.2, 0.0), b + (0.6, 0.2, 0.0)), "backwards": (b, a)}[case]
    p, q = np.array(ends[0]), np.array(ends[1])
    curve = _curve_object("Line", "BEZIER", [p, p + (q - p) / 3, p + 2 * (q - p) / 3, q])
    request = _run(mixamo, model, tiny_model, curve, 1.0)
    path = _request_path_world(mixamo, request)
    np.testing.assert_allclose(path[[0, -1]], [a, b], atol=1e-6)
    assert _distance_to_polyline(path, np.stack([a, b])).max() < 1e-3
    progress = (path - a) @ ahead
    assert np.all(np.diff(progress) > 0)


def test_shorter_bent_curve_keeps_its_bend(mixamo, model, tiny_model):
    a, b = key_roots(mixamo)
    half = a + 0.5 * (b - a)
    ctrl = _bend(np.stack([a, half]), sideways=0.3)
    request = _run(mixamo, model, tiny_model, _curve_object("Short", "BEZIER", ctrl), 1.0)
    path = _request_path_world(mixamo, request)
    np.testing.assert_allclose(path[[0, -1]], [a, b], atol=1e-6)
    lateral = path[:, 0] - a[0]
    assert 0.2 < lateral.max() < 0.35 and lateral.min() > -1e-6     # the bulge survives the stretch


def _baked(model_fixture, tiny_model, curve, tau):
    bpy.ops.wm.read_homefile(use_empty=True)
    ob = rb.mixamo_rig()
    from phasebetween_addon import rig_io

    rb.key_two_poses(ob, rig_io.detect_rig_map(ob).bones, rb.MIXAMO_EXTRA, rb.MIXAMO_MOVED_PROPS)
    h.select_keys(ob, (rb.KEY_A, rb.KEY_B))
    if curve is not None:
        curve = _curve_object("Walkway", curve, _bend(key_roots(ob)))
    request = _run(ob, model_fixture, tiny_model, curve, tau)
    return h.snapshot(ob), request


def test_path_blend_zero_ignores_the_curve(addon, model, tiny_model):
    plain, r0 = _baked(model, tiny_model, None, 0.0)
    with_curve, r1 = _baked(model, tiny_model, "BEZIER", 0.0)
    assert r0.path is None and r1.path is None
    h.assert_same(with_curve, plain)                                  # bit-identical F-curves
    followed, r2 = _baked(model, tiny_model, "BEZIER", 1.0)
    assert r2.path is not None
    differs = any(not np.array_equal(followed[k]["co"], plain[k]["co"]) for k in plain)
    assert differs                                                    # at Path Blend 1 the curve is used


def test_unusable_curve_is_ignored_at_zero_and_refused_above(mixamo, model, tiny_model):
    curve = _curve_object("Tube", "NURBS", _bend(key_roots(mixamo)))
    curve.data.bevel_depth = 0.05
    s = mixamo.phasebetween
    s.path, s.tau = curve, 0.5
    before = h.snapshot(mixamo)
    with pytest.raises(RuntimeError, match="bevel"):
        h.run_inbetween(mixamo, model_path=tiny_model)
    h.assert_same(h.snapshot(mixamo), before)
    s.tau = 0.0
    assert h.run_inbetween(mixamo, model_path=tiny_model) == {"FINISHED"}


@pytest.mark.needs_model
@pytest.mark.parametrize("kind", ["BEZIER", "NURBS"])
def test_trained_model_follows_the_path(mixamo, quality_model, kind):
    from phasebetween_addon import runtime_bridge

    model = runtime_bridge.load_inbetweener(quality_model)
    roots = key_roots(mixamo)
    curve = _curve_object("Walkway", kind, _bend(roots))
    request = _run(mixamo, model, quality_model, curve, 1.0)
    path = _request_path_world(mixamo, request)
    frames = np.arange(rb.KEY_A + 1, rb.KEY_B)
    baked = []
    for f in frames:
        bpy.context.scene.frame_set(int(f))
        baked.append(rb.bone_points(mixamo, [rb.PREFIX + "Hips"])[0, 0])
    root = _flat(np.array(baked))
    off = _distance_to_polyline(root, path)
    u = (frames - rb.KEY_A) / (rb.KEY_B - rb.KEY_A)
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=-1))])
    at_time = np.stack([np.interp(u * s[-1], s, path[:, k]) for k in range(3)], -1)
    lag = np.linalg.norm(root - at_time, axis=-1)
    print(f"\n[{kind}] root to path: max {off.max() * 100:.1f} cm, mean {off.mean() * 100:.1f} cm; "
          f"to the constant-speed point: max {lag.max() * 100:.1f} cm; path length {s[-1]:.2f} m")
    assert off.max() < FOLLOW_TOLERANCE, f"the root leaves the path by {off.max() * 100:.1f} cm"
    assert math.isfinite(lag.max())


def test_the_rule_is_in_the_tooltips(addon):
    props = bpy.types.Object.bl_rna.properties["phasebetween"].fixed_type.properties
    path_tip, tau_tip = props["path"].description, props["tau"].description
    for words in ("Bezier or NURBS", "on the floor", "stretched or squeezed", "first key's root", "second key's"):
        assert words in path_tip
    assert "ignored" in tau_tip
