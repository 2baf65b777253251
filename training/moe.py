"""Mixture-of-experts in-betweener: gating on the phase block, three expert-blended layers.

The network: docs/network.md §Mixture of experts.

Each blended layer is computed as one GEMM, ``x @ W_all`` with ``W_all`` of shape
``[in, experts * out]``, then mixed with the gate weights: the output-blend form,
equal to blending the weights, and ~8x faster on CPU than an einsum over
``[experts, in, out]``.  Normalisation statistics are buffers inside the model,
so the exported graph takes raw features and returns raw outputs.
"""
from __future__ import annotations

import dataclasses
import math

import torch
import torch.nn as nn

from model_runtime import features as FT


@dataclasses.dataclass(frozen=True)
class MoEConfig:
    experts: int = 8
    hidden: int = 512
    gating_hidden: int = 128
    dropout: float = 0.3
    n_in: int = FT.INPUT.size
    n_out: int = FT.OUTPUT.size
    gating_start: int = FT.GATING.start
    gating_stop: int = FT.GATING.stop
    zero_gating: bool = False     # the no-phase ablation: gating input replaced by zeros


def _uniform(shape, fan_in, fan_out):
    bound = math.sqrt(6.0 / (fan_in * fan_out))   # the reference init (product, not Glorot's sum)
    return nn.Parameter(torch.empty(shape).uniform_(-bound, bound))


class BlendedLinear(nn.Module):
    def __init__(self, experts: int, n_in: int, n_out: int):
        super().__init__()
        self.experts, self.n_out = experts, n_out
        self.W = _uniform((n_in, experts * n_out), n_in, n_out)
        self.b = nn.Parameter(torch.zeros(experts, n_out))

    def forward(self, x, g):
        """x (B, in), g (B, E) -> (B, out)."""
        h = (x @ self.W).view(x.shape[0], self.experts, self.n_out)
        return torch.bmm(g.unsqueeze(1), h).squeeze(1) + g @ self.b


class MoE(nn.Module):
    def __init__(self, cfg: MoEConfig = MoEConfig()):
        super().__init__()
        self.cfg = cfg
        n_gate = cfg.gating_stop - cfg.gating_start
        self.register_buffer("x_mean", torch.zeros(cfg.n_in))
        self.register_buffer("x_std", torch.ones(cfg.n_in))
        self.register_buffer("y_mean", torch.zeros(cfg.n_out))
        self.register_buffer("y_std", torch.ones(cfg.n_out))
        self.drop = nn.Dropout(cfg.dropout)
        self.g1 = nn.Linear(n_gate, cfg.gating_hidden)
        self.g2 = nn.Linear(cfg.gating_hidden, cfg.gating_hidden)
        self.g3 = nn.Linear(cfg.gating_hidden, cfg.experts)
        for lin in (self.g1, self.g2, self.g3):
            lin.weight = _uniform(lin.weight.shape, lin.in_features, lin.out_features)
            nn.init.zeros_(lin.bias)
        n_main = cfg.gating_start
        self.l1 = BlendedLinear(cfg.experts, n_main, cfg.hidden)
        self.l2 = BlendedLinear(cfg.experts, cfg.hidden, cfg.hidden)
        self.l3 = BlendedLinear(cfg.experts, cfg.hidden, cfg.n_out)

    def set_normalisation(self, x_mean, x_std, y_mean, y_std):
        for name, v in (("x_mean", x_mean), ("x_std", x_std), ("y_mean", y_mean), ("y_std", y_std)):
            getattr(self, name).copy_(torch.as_tensor(v, dtype=torch.float32))

    def forward_normalised(self, xn):
        """Normalised input (B, n_in) -> normalised output (B, n_out), gate weights (B, E)."""
        cfg = self.cfg
        gx = xn[:, cfg.gating_start:cfg.gating_stop]
        if cfg.zero_gating:
            gx = torch.zeros_like(gx)
        e = nn.functional.elu
        g = e(self.g1(self.drop(gx)))
        g = e(self.g2(self.drop(g)))
        g = torch.softmax(self.g3(self.drop(g)), dim=-1)
        x = xn[:, :cfg.gating_start]
        h = e(self.l1(self.drop(x), g))
        h = e(self.l2(self.drop(h), g))
        return self.l3(self.drop(h), g), g

    def forward(self, X):
        """Raw features X (B, n_in) -> raw outputs Y (B, n_out), gate weights G (B, E)."""
        yn, g = self.forward_normalised((X - self.x_mean) / self.x_std)
        return yn * self.y_std + self.y_mean, g


def n_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
