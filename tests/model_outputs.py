"""A model's outputs with the gating of its experts, for tests (the runtime reads only the outputs)."""
from __future__ import annotations

import numpy as np

from model_runtime import contract


def run_with_gating(session, X) -> tuple[np.ndarray, np.ndarray]:
    """A ModelSession's model on (B, INPUT.size) inputs -> Y (B, OUTPUT.size), G (B, experts)."""
    Y, G = session._sess.run([contract.OUTPUT_NAME, contract.GATING_NAME],
                             {contract.INPUT_NAME: np.ascontiguousarray(X, np.float32)})
    return Y, G
