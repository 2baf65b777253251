"""Phase manifold buffer rules (docs/features.md §Phase update, §Buffer interpolation).

A phase channel is stored as a unit vector u = (sin 2 pi phi, cos 2 pi phi), an
amplitude A and a frequency F (Hz); phi is in cycles. The gating input is A * u.
Given phases (a gap's ``initial_phases``) come as (phi, f, A), the PAE's layout.
"""
from __future__ import annotations

import numpy as np

TWO_PI = 2.0 * np.pi


def phase_vector(phi) -> np.ndarray:
    """Phase values (...) in cycles -> unit vectors (..., 2) = (sin 2 pi phi, cos 2 pi phi)."""
    a = TWO_PI * np.asarray(phi, np.float64)
    return np.stack([np.sin(a), np.cos(a)], axis=-1)


def phase_value(u) -> np.ndarray:
    """Unit vectors (..., 2) -> phase values in [0, 1) cycles."""
    return np.mod(np.arctan2(u[..., 0], u[..., 1]) / TWO_PI, 1.0)


def advance(u, shift_cycles) -> np.ndarray:
    """Rotate phase vectors (..., 2) forward by shift (...) cycles: phi -> phi + shift."""
    a = TWO_PI * np.asarray(shift_cycles, np.float64)
    c, s = np.cos(a), np.sin(a)
    return np.stack([u[..., 0] * c + u[..., 1] * s, u[..., 1] * c - u[..., 0] * s], axis=-1)


def update(u, pred, dt: float = 1.0 / 30.0, stability: float = 0.5):
    """DeepPhase update for stored vectors u (..., 2) and predictions pred (..., 4) = (x, y, a, f).

    docs/features.md §Phase update.

    u_adv = u advanced by |f| dt cycles; u_new = slerp(u_adv, normalize(x, y), stability) (phase-value form:
    phi_new = phi_adv + stability * wrap(phi_pred - phi_adv), wrap to (-1/2, 1/2]). A zero (x, y) keeps u_adv.
    Returns u_new (..., 2), A = |a| (...), F = |f| (...).
    """
    u, pred = np.asarray(u, np.float64), np.ascontiguousarray(pred, np.float64)
    samples = np.empty(np.broadcast_shapes(u.shape[:-1], pred.shape[:-1]) + (4,))
    samples[..., 0:2] = u
    update_samples(samples, pred, dt, stability)
    return samples[..., 0:2], samples[..., 2], samples[..., 3]


def update_samples(samples, pred, dt: float = 1.0 / 30.0, stability: float = 0.5) -> None:
    """:func:`update` in place on stored samples (..., 4) = (u_x, u_y, A, F), the phase buffer's layout;
    pred (..., 4). Both need a contiguous last axis: (u_x, u_y) and (x, y) are read as complex numbers
    u_x + i u_y = i exp(-i 2 pi phi), so advancing by c cycles is a product with exp(-i 2 pi c)."""
    np.abs(pred[..., 2:4], out=samples[..., 2:4])                           # A = |a|, F = |f|
    u = samples[..., 0:2].view(np.complex128)[..., 0]
    u_adv = u * np.exp(samples[..., 3] * (-2j * np.pi * dt))                # advanced by F dt cycles
    # signed angle from u_adv to (x, y) in (-pi, pi]: 2 pi wrap(phi_pred - phi_adv) (0 when (x, y) = 0)
    z = u_adv * pred[..., 0:2].view(np.complex128)[..., 0].conj()
    turn = np.arctan2(z.imag, z.real)                                       # np.angle(z), without its wrapper
    np.multiply(u_adv, np.exp(turn * (-1j * stability)), out=u)


def interpolate(u_prev, u_next, A_prev, A_next, F_prev, F_next, w):
    """Samples between two keys (docs/features.md §Buffer interpolation):
    rotate u_prev forward by w * Delta, Delta = (phi_next - phi_prev) mod 1;
    lerp A and F. u_* (..., 2), A_*/F_* (...), w broadcast over (...). Returns u, A, F."""
    delta = np.mod(phase_value(u_next) - phase_value(u_prev), 1.0)
    return advance(u_prev, w * delta), A_prev + (A_next - A_prev) * w, F_prev + (F_next - F_prev) * w


def buffer_rows(phases) -> np.ndarray:
    """Phases (..., 3) = (phi cycles, f Hz, A) -> stored samples (..., 4) = (sin 2 pi phi, cos 2 pi phi, A, F).

    All zeros give the zero sample (u = (0, 1), A = F = 0), what a buffer without given phases holds.
    """
    p = np.asarray(phases, np.float64)
    return np.concatenate([phase_vector(p[..., 0]), p[..., 2:3], p[..., 1:2]], axis=-1)
