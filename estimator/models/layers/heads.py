"""Flattened linear forecasting heads shared across the wrench channels (digest §1.6, paper Eq. 9-11)."""

from __future__ import annotations

from torch import Tensor, nn

__all__ = ["FlattenLinearHeads"]


class FlattenLinearHeads(nn.Module):
    """(B, 6, N, D) -> per head (B, T, 6): flatten (N, D), one shared Dropout, one ``Linear(N*D -> T)`` per head.

    ``names`` picks which heads exist ('trend', 'mu', 'logvar'); the same weights serve every wrench channel.
    """

    def __init__(self, in_features: int, pred_len: int, dropout: float, names: tuple[str, ...]):
        super().__init__()
        self.names = tuple(names)
        self.dropout = nn.Dropout(dropout)
        self.linears = nn.ModuleDict({name: nn.Linear(in_features, pred_len) for name in self.names})

    def forward(self, z: Tensor) -> dict[str, Tensor]:
        """(B, C, N, D) -> {name: (B, T, C)}."""
        b, c = z.shape[:2]
        flat = self.dropout(z.reshape(b * c, -1))
        return {name: lin(flat).reshape(b, c, -1).transpose(1, 2) for name, lin in self.linears.items()}
