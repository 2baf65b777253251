"""Short gaps lean on the keys' interpolation (model_runtime.short_gaps): the share, the keys still met, only
short gaps changed, and on real validation walks (cold) a 5-frame fill closer to the capture than the plain
interpolation. (On walks the network alone is closer still; over the whole validation split it is not:
docs/features.md §Short gaps.)"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from evaluation import baselines
from model_runtime import quat
from model_runtime.short_gaps import interpolation_share
from model_runtime.types import FillOptions

SHORT = 6   # gap length in frames between the keys: 5 generated frames


def test_the_share_is_full_on_short_gaps_and_fades_out():
    opts = FillOptions()
    full, none = opts.short_gap_frames
    shares = [interpolation_share(k, opts.short_gap_interp, opts.short_gap_frames) for k in range(1, 40)]
    assert shares[:full] == [opts.short_gap_interp] * full
    assert all(s == 0.0 for s in shares[none - 1:])
    assert all(a >= b for a, b in zip(shares, shares[1:], strict=False))
    assert interpolation_share(3, 0.0, opts.short_gap_frames) == 0.0


def test_short_gaps_still_meet_both_keys_exactly(tiny, walk_takes, key_request, key_residuals):
    reqs = [key_request(t, s, L) for t in walk_takes[:3] for s, L in ((10, 5), (30, SHORT), (50, 8))]
    for req, res in zip(reqs, tiny.fill(reqs, 30.0), strict=False):
        rot_end, pos_end, rot_start, pos_start = key_residuals(res, req)
        assert max(rot_end, rot_start) < 1e-6 and max(pos_end, pos_start) < 1e-9


def test_the_share_changes_short_gaps_only(tiny, walk_takes, key_request):
    reqs = [key_request(walk_takes[0], 20, SHORT)]
    mixed, = tiny.fill(reqs, 30.0)
    alone, = tiny.fill(reqs, 30.0, options=FillOptions(short_gap_interp=0.0))
    longer = [key_request(walk_takes[0], 20, 12)]
    np.testing.assert_array_equal(tiny.fill(longer, 30.0)[0].local_rot,
                                  tiny.fill(longer, 30.0, options=FillOptions(short_gap_interp=0.0))[0].local_rot)
    assert np.abs(mixed.local_rot - alone.local_rot).max() > 1e-3


def _rotation_error(results, reqs, takes_and_starts):
    """Mean joint angle (rad) between each fill and the capture's frames."""
    errs = []
    for res, (take, start) in zip(results, takes_and_starts, strict=False):
        truth = quat.normalize(take["std_local_rot"][start + 1:start + SHORT].astype(float))
        errs.append(quat.angle_between(quat.normalize(res.local_rot), truth).mean())
    return float(np.mean(errs))


@pytest.mark.needs_model
def test_a_five_frame_fill_is_closer_to_the_capture_than_the_interpolation_on_walks(model, walk_takes, key_request):
    picks = [(t, s) for t in walk_takes for s in range(10, len(t["std_local_rot"]) - SHORT, 37)]
    reqs = [key_request(t, s, SHORT) for t, s in picks]
    filled = model.fill(reqs, 30.0)
    interp = [baselines.interpolate_linear_slerp(r.start_local_rot, r.start_hips_pos, r.target_local_rot,
                                                 r.target_hips_pos, SHORT - 1)[0] for r in reqs]
    alone = model.fill(reqs, 30.0, options=FillOptions(short_gap_interp=0.0))
    e_fill = _rotation_error(filled, reqs, picks)
    e_alone = _rotation_error(alone, reqs, picks)
    e_interp = _rotation_error([dataclasses.replace(a, local_rot=q) for a, q in zip(alone, interp, strict=False)],
                               reqs, picks)
    print(f"\n{len(reqs)} 5-frame gaps, mean joint angle to the capture: fill {np.degrees(e_fill):.3f} deg, "
          f"network alone {np.degrees(e_alone):.3f}, interpolation {np.degrees(e_interp):.3f}")
    assert e_fill < e_interp
