"""Output plausibility probe for models that carry no weights hash: one step on a neutral standing gap.

A damaged or foreign model can load and still produce absurd motion (joints kilometres
away). Before such a model is used, it runs the first step of a fixed request (the
skeleton's rest pose standing on the floor, held for 1 s) and every output must be
finite and at most MAX_OUTPUT in magnitude. Trained models stay below 10 on real gaps.
"""
from __future__ import annotations

import numpy as np

from . import quat
from .errors import ModelError
from .gapsetup import build_setup, validate
from .rollout import rollout
from .skeleton import SKELETON
from .types import FillOptions, GapRequest

MAX_OUTPUT = 1.0e3
"""Largest plausible |output| (metres, m/s, unit directions, phases); the shipped model stays below 10."""
PROBE_S = 1.0


def probe_request() -> GapRequest:
    """The rest pose standing on the floor, start and target alike, PROBE_S apart."""
    q = np.tile([1.0, 0.0, 0.0, 0.0], (SKELETON.n_joints, 1))
    world, _ = quat.fk(q, np.zeros(3), SKELETON.offsets, SKELETON.parents)
    hips = np.array([0.0, -world[:, 1].min(), 0.0])
    return GapRequest(q, hips, q, hips, PROBE_S)


class _OneStep(Exception):
    """Ends the probe's rollout after its first network run."""


def first_step_outputs(run, styles: tuple[str, ...]) -> np.ndarray:
    """The model's outputs Y (1, OUTPUT.size) of the probe's first step. run: X -> Y."""
    outputs = []

    def recording(X):
        Y = np.asarray(run(X))
        outputs.append(Y)
        raise _OneStep

    setup = build_setup(validate(probe_request(), 0, 30.0, styles, PROBE_S), styles)
    try:
        rollout(recording, [setup], FillOptions())
    except _OneStep:
        pass
    return outputs[0]


def check_plausible(run, styles: tuple[str, ...], where: str) -> None:
    """Raise ModelError when the probe's first outputs are not finite or exceed MAX_OUTPUT."""
    Y = first_step_outputs(run, styles)
    finite = np.isfinite(Y)
    largest = float(np.abs(Y[finite]).max()) if finite.any() else float("nan")
    if finite.all() and largest <= MAX_OUTPUT:
        return
    what = (f"{int((~finite).sum())} of {Y.size} outputs are NaN or infinite" if not finite.all()
            else f"outputs reach {largest:.3g} (a trained model stays below {MAX_OUTPUT:g})")
    raise ModelError(f"{where} gives implausible results on a standing pose ({what}): its weights are damaged or it "
                     "is not a trained PhaseBetween model, so nothing was baked. Choose another model file, or "
                     "reinstall the extension for the shipped one.")
