"""The HINT network (HINT paper, Fig. 2) and its Precision Averaging layer (Eq. 1), in torch.

Inputs and outputs are in normalized units (see `baselines.hint`).
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from baselines.hint.config import HintConfig


def precision_from_outputs(m: torch.Tensor, min_precision: float) -> torch.Tensor:
    """(..., 2, 2) positive definite precision from the branch's 4 linear outputs (..., 4).

    The paper: "the output 4 nodes represent the 2-dimensional precision matrix". Read row-major
    as M = [[m0, m1], [m2, m3]], they give the Cholesky factor

        L = [[softplus(m0) + ε, 0], [(m1 + m2) / 2, softplus(m3) + ε]],   Σ⁻¹ = L Lᵀ,

    i.e. the off-diagonal of M is symmetrized (so no output unit is dead) and the diagonal kept
    positive, which makes Σ⁻¹ symmetric positive definite (eigenvalues > 0, det = L00² L11²) for
    any network output.
    """
    l00 = F.softplus(m[..., 0]) + min_precision
    l10 = 0.5 * (m[..., 1] + m[..., 2])
    l11 = F.softplus(m[..., 3]) + min_precision
    a = l00 * l00
    b = l00 * l10
    d = l10 * l10 + l11 * l11
    return torch.stack([torch.stack([a, b], -1), torch.stack([b, d], -1)], -2)


def precision_average_step(
    p_old: torch.Tensor,
    lam_old: torch.Tensor,
    p_new: torch.Tensor,
    lam_new: torch.Tensor,
    gamma: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """One step of the Precision Averaging layer (HINT Eq. 1).

    Args:
        p_old: (..., 2) previous averaged estimate.
        lam_old: (..., 2, 2) its precision (zeros before the first frame, so the first output
            is ``(p_new, Σ_new⁻¹)``).
        p_new: (..., 2) this frame's estimate from the network.
        lam_new: (..., 2, 2) its precision from the network.
        gamma: discount of the old estimate.

    Returns:
        ``(p, Σ⁻¹)`` with Σ⁻¹ = Σ_new⁻¹ + γ Σ_old⁻¹ and p = Σ (Σ_new⁻¹ p_new + γ Σ_old⁻¹ p_old).

    The machine-converted Eq. 1 prints p as a fraction "(Σ_new⁻¹ p_new + γ Σ_old⁻¹ p_old) /
    (Σ_new⁻¹ + γ Σ_old⁻¹)"; with matrices the division is the left-multiplication by the inverse
    of the summed precision (the standard precision-weighted average the prose describes: "averages
    previously estimated positions based on their confidence"). The 2×2 inverse is written out
    (adjugate / determinant); the summed precision is symmetric positive definite.
    """
    lam = lam_new + gamma * lam_old
    rhs = (lam_new @ p_new.unsqueeze(-1) + gamma * (lam_old @ p_old.unsqueeze(-1))).squeeze(-1)
    a, b, c, d = lam[..., 0, 0], lam[..., 0, 1], lam[..., 1, 0], lam[..., 1, 1]
    det = a * d - b * c
    x = (d * rhs[..., 0] - b * rhs[..., 1]) / det
    y = (a * rhs[..., 1] - c * rhs[..., 0]) / det
    return torch.stack([x, y], -1), lam


def precision_average(
    p_new: torch.Tensor, lam_new: torch.Tensor, gamma: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Eq. 1 run over a sequence: (B, T, 2), (B, T, 2, 2) → averaged (B, T, 2), (B, T, 2, 2)."""
    p = torch.zeros_like(p_new[:, 0])
    lam = torch.zeros_like(lam_new[:, 0])
    ps, lams = [], []
    for t in range(p_new.shape[1]):
        p, lam = precision_average_step(p, lam, p_new[:, t], lam_new[:, t], gamma)
        ps.append(p)
        lams.append(lam)
    return torch.stack(ps, 1), torch.stack(lams, 1)


def _dense(sizes: tuple[int, ...], n_in: int) -> tuple[nn.Sequential, int]:
    layers: list[nn.Module] = []
    for n in sizes:
        layers += [nn.Linear(n_in, n), nn.Tanh()]
        n_in = n
    return nn.Sequential(*layers), n_in


class HintNet(nn.Module):
    """The network of HINT Fig. 2 up to (not including) Precision Averaging (normalized units)."""

    def __init__(self, cfg: HintConfig) -> None:
        super().__init__()
        self.encoder, n = _dense(cfg.encoder_sizes, 3)
        self.lstm = nn.LSTM(n, cfg.lstm_size, batch_first=True)
        self.head, n_feat = _dense(cfg.head_sizes, cfg.lstm_size)
        self.position = nn.Linear(n_feat, 2)
        self.precision, n = _dense(cfg.precision_sizes, 2 + n_feat)
        self.precision_out = nn.Linear(n, 4)
        self.min_precision = cfg.min_precision
        self.hand_residual = cfg.hand_residual

    def forward(
        self,
        x: torch.Tensor,
        state: tuple[torch.Tensor, torch.Tensor] | None = None,
        hand: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """x: (B, T, 3) normalized input → p_new (B, T, 2), Σ_new⁻¹ (B, T, 2, 2), LSTM (h, c).

        `hand` (B, T, 3) is the normalized hand the skip connection adds (None: `x` is the
        hand itself, HINT's input)."""
        z, state = self.lstm(self.encoder(x), state)
        feat = self.head(z)
        p = self.position(feat)
        if self.hand_residual:
            p = p + (x if hand is None else hand)[..., :2]
        m = self.precision_out(self.precision(torch.cat([p, feat], -1)))
        return p, precision_from_outputs(m, self.min_precision), state
