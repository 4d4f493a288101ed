"""The network of `PopNet`: a GRU over the hand's motion, then a shared scorer per target token.

``logit_k = MLP([token_k, h])``: the first layer is split in a token part and a hidden-state part
(computed once per frame), so a frame costs one GRU step on the GRU's clock and one small MLP over
K tokens. The ``fixed`` head (an ablation) maps ``[h, d, v]`` to K logits instead.
"""

from __future__ import annotations

import itertools

import torch
from torch import nn

from baselines.popnet.config import PopNetConfig
from baselines.popnet.features import N_HAND, N_TOKEN, token_features


class PopNetModule(nn.Module):
    """GRU encoder and target scorer (see the module docstring).

    Args:
        config: the predictor's options (sizes, head, length unit).
        n_fixed: K of the ``fixed`` head (ignored by the ``tokens`` head).
    """

    def __init__(self, config: PopNetConfig, n_fixed: int | None = None) -> None:
        super().__init__()
        self.scale_m = float(config.scale_m)
        self.head = config.head
        self.gru = nn.GRU(N_HAND, config.hidden, batch_first=True)
        sizes = config.scorer_sizes
        if self.head == "tokens":
            self.tok_in = nn.Linear(N_TOKEN, sizes[0])
            self.h_in = nn.Linear(config.hidden, sizes[0], bias=False)
            out = 1
        else:
            if n_fixed is None:
                raise ValueError("the fixed head needs n_fixed (the layout's K)")
            self.tok_in = nn.Linear(config.hidden + 6, sizes[0])
            out = int(n_fixed)
        layers: list[nn.Module] = [nn.Tanh()]
        for a, b in itertools.pairwise(sizes):
            layers += [nn.Linear(a, b), nn.Tanh()]
        layers.append(nn.Linear(sizes[-1], out))
        self.mlp = nn.Sequential(*layers)

    def encode(
        self, x: torch.Tensor, state: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """GRU over hand features `x` (B, N, N_HAND): outputs (B, N, H) and the last state."""
        return self.gru(x, state)

    def score(
        self, h: torch.Tensor, t0: torch.Tensor, d: torch.Tensor, v: torch.Tensor
    ) -> torch.Tensor:
        """(..., K) logits from the GRU output `h` (..., H), the targets `t0` (..., K, 3), the
        displacement `d` (..., 3) and velocity `v` (..., 3) (reach frame, metres, m/s)."""
        if self.head == "fixed":
            x = torch.cat([h, d / self.scale_m, v], dim=-1)
            return self.mlp(self.tok_in(x))
        tok = token_features(t0, d, v, self.scale_m)
        z = self.tok_in(tok) + self.h_in(h).unsqueeze(-2)
        return self.mlp(z).squeeze(-1)
