"""The LTD-style comparator of FST-Trans: DCT + graph convolution with a learnable adjacency
(Mao et al. 2019, "Learning Trajectory Dependencies for Human Motion Prediction"), registered as
``"ltd_gcn"``.

Coordinates: metres, local (see `baselines.forecast_baselines`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import nn

from baselines.base import PredictorConfig
from baselines.forecast_baselines.motion import dct_matrix
from baselines.forecast_baselines.predictor import ForecastConfig, NetForecastPredictor
from baselines.registry import register
from human_models import N_JOINTS


class GraphConv(nn.Module):
    """Graph convolution with a learnable adjacency (LTD Sec. 3.2): ``H' = A H W + b``.

    Input (B, K, F_in) with K nodes (joint coordinates) -> (B, K, F_out); A (K, K) is learned,
    not the kinematic tree.
    """

    def __init__(self, in_features: int, out_features: int, n_nodes: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(in_features, out_features))
        self.adjacency = nn.Parameter(torch.empty(n_nodes, n_nodes))
        self.bias = nn.Parameter(torch.empty(out_features))
        # uniform(±1/sqrt(F_out)), as in LTD's reference implementation
        bound = 1.0 / math.sqrt(out_features)
        for p in (self.weight, self.adjacency, self.bias):
            nn.init.uniform_(p, -bound, bound)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.adjacency @ (x @ self.weight) + self.bias


class GCBlock(nn.Module):
    """LTD's residual block: two graph convolutions, each with batch norm, tanh and dropout,
    plus the identity."""

    def __init__(self, features: int, n_nodes: int, dropout: float) -> None:
        super().__init__()
        self.gc1 = GraphConv(features, features, n_nodes)
        self.bn1 = nn.BatchNorm1d(n_nodes * features)
        self.gc2 = GraphConv(features, features, n_nodes)
        self.bn2 = nn.BatchNorm1d(n_nodes * features)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, k, f = x.shape
        y = self.drop(torch.tanh(self.bn1(self.gc1(x).reshape(b, -1)).reshape(b, k, f)))
        y = self.drop(torch.tanh(self.bn2(self.gc2(y).reshape(b, -1)).reshape(b, k, f)))
        return y + x


class LtdGcn(nn.Module):
    """DCT + GCN forecaster (LTD, Mao et al. 2019).

    The padded sequence (B, T, J, 3) is projected on the first L DCT bases; each joint coordinate
    is a graph node whose feature is its L coefficients; an input graph convolution, residual
    GC blocks and an output graph convolution predict the coefficients of the whole sequence as
    a residual over the input's; the iDCT gives (B, T, J, 3).
    """

    def __init__(
        self, n_frames: int, n_coeffs: int, hidden: int, n_blocks: int, dropout: float
    ) -> None:
        super().__init__()
        if not 1 <= n_coeffs <= n_frames:
            raise ValueError(f"n_coeffs must be in 1..{n_frames}, got {n_coeffs}")
        nodes = N_JOINTS * 3
        d = torch.as_tensor(dct_matrix(n_frames)[:n_coeffs], dtype=torch.float32)
        self.register_buffer("dct", d, persistent=False)
        self.gc_in = GraphConv(n_coeffs, hidden, nodes)
        self.bn_in = nn.BatchNorm1d(nodes * hidden)
        self.blocks = nn.ModuleList(GCBlock(hidden, nodes, dropout) for _ in range(n_blocks))
        self.gc_out = GraphConv(hidden, n_coeffs, nodes)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, t, j, c = x.shape
        coeffs = torch.einsum("lt,btk->bkl", self.dct, x.reshape(b, t, j * c))  # (B, nodes, L)
        y = self.gc_in(coeffs)
        y = self.drop(torch.tanh(self.bn_in(y.reshape(b, -1)).reshape(y.shape)))
        for blk in self.blocks:
            y = blk(y)
        out = self.gc_out(y) + coeffs
        return torch.einsum("lt,bkl->btk", self.dct, out).reshape(b, t, j, c)


@dataclass(frozen=True)
class LtdGcnConfig(ForecastConfig):
    """Options of the LTD-style comparator.

    LTD's published sizes: ``hidden=256``, 12 residual GC blocks (``n_blocks=12``), dropout 0.5,
    Adam (lr 5e-4). The CPU defaults are smaller; for a like-for-like comparison the training
    schedule (epochs, batch, lr and its decay) matches `FstTransConfig`'s.
    """

    n_coeffs: int = 20  # L; FST-Trans Sec. 4.3 uses 20 for both models' DCT
    hidden: int = 64  # LTD: 256
    n_blocks: int = 2  # LTD: 12
    dropout: float = 0.2  # LTD: 0.5
    epochs: int = 24
    batch_size: int = 64
    lr: float = 1e-3  # LTD: 5e-4
    lr_gamma: float = 0.9
    lr_decay_every: int = 1
    seed: int = 0
    progress: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 1 <= self.n_coeffs <= self.history + self.horizon:
            raise ValueError(
                f"n_coeffs must be in 1..history+horizon={self.history + self.horizon}"
            )
        if self.hidden < 1 or self.n_blocks < 0 or self.epochs < 0 or self.batch_size < 1:
            raise ValueError("hidden, batch_size >= 1 and n_blocks, epochs >= 0 required")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")


@register
class LtdGcnPredictor(NetForecastPredictor):
    """The LTD-style DCT + GCN forecaster as a predictor (see `LtdGcn`, `ForecastPredictor`)."""

    name: ClassVar[str] = "ltd_gcn"
    config_cls: ClassVar[type[PredictorConfig]] = LtdGcnConfig
    config: LtdGcnConfig

    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        # small options for fast tests
        "tiny": {
            "history": 5,
            "horizon": 8,
            "n_coeffs": 6,
            "hidden": 8,
            "n_blocks": 1,
            "epochs": 1,
            "progress": False,
        },
        # LTD's published sizes (Mao et al. 2019) at FST-Trans's horizon
        "paper": {"horizon": 100, "hidden": 256, "n_blocks": 12, "dropout": 0.5, "lr": 5e-4},
    }

    def _new_net(self) -> LtdGcn:
        c = self.config
        return LtdGcn(c.history + c.horizon, c.n_coeffs, c.hidden, c.n_blocks, c.dropout)
