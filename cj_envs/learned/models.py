"""The networks of the learned estimators (torch): a multilayer perceptron for systems whose shape
is a function of the actuation (the hybrid arm), a GRU for systems whose shape depends on the path
(the notched tube's friction). Both work in normalised units (inputs and outputs standardised by
the statistics a checkpoint stores)."""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

__all__ = ["MLP", "GRUNet", "build_network"]


class MLP(nn.Module):
    """``layers`` hidden layers of ``hidden`` units with SiLU, then a linear output layer."""

    def __init__(self, n_in: int, n_out: int, hidden: int = 256, layers: int = 3) -> None:
        super().__init__()
        mods: list[nn.Module] = []
        width = n_in
        for _ in range(layers):
            mods += [nn.Linear(width, hidden), nn.SiLU()]
            width = hidden
        mods.append(nn.Linear(width, n_out))
        self.net = nn.Sequential(*mods)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class GRUNet(nn.Module):
    """A one-layer GRU of ``hidden`` units over the steps of a path (its state carries the
    friction memory), read out by an MLP head of ``head_layers`` × ``hidden`` SiLU units; the
    input is first lifted by one SiLU layer. ``forward(x (B, T, F), h0 (1, B, H) or None)``
    returns (outputs (B, T, O), final state)."""

    def __init__(self, n_in: int, n_out: int, hidden: int = 128, head_layers: int = 1) -> None:
        super().__init__()
        self.lift = nn.Sequential(nn.Linear(n_in, hidden), nn.SiLU())
        self.gru = nn.GRU(hidden, hidden, batch_first=True)
        self.head = MLP(hidden + n_in, n_out, hidden=hidden, layers=head_layers)

    def forward(self, x: torch.Tensor, h0: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        seq, h = self.gru(self.lift(x), h0)
        return self.head(torch.cat([seq, x], dim=-1)), h


def build_network(kind: str, n_in: int, n_out: int, arch: dict[str, Any]) -> nn.Module:
    """The network of a checkpoint's ``arch`` (``{"kind": "mlp"|"gru", ...sizes}``)."""
    if kind == "mlp":
        return MLP(n_in, n_out, hidden=int(arch.get("hidden", 256)), layers=int(arch.get("layers", 3)))
    if kind == "gru":
        return GRUNet(n_in, n_out, hidden=int(arch.get("hidden", 128)), head_layers=int(arch.get("layers", 1)))
    raise ValueError(f"unknown network kind {kind!r}; known: 'mlp', 'gru'")
