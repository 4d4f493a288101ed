r"""FST-Trans: the Fast Spatial–Temporal Transformer for human assembly motion (FST-Trans paper,
"An Accurate Prediction Method of Human Assembly Motion for Human–Robot Collaboration"),
implemented equation by equation.

Pipeline (Sec. 3):

1. The history $X_{1:H}$ (H, 13, 3) is padded with its last frame to $H + F$ frames and
   projected on the first $L$ rows of the orthonormal DCT-II basis: $Y = D_L \tilde X$
   (Eqs. 1–2; `dct_matrix`).
2. $H_0 = \mathrm{Linear}(Y) + E_S + E_T$ (Eq. 3): one linear layer 3 -> d per (coefficient,
   joint) and learnable joint (J, d) and temporal (L, d) position encodings.
3. N FST blocks (Eqs. 5–14, `FstBlock`): LN, spatial (J×J per coefficient) and temporal (L×L per
   joint) multi-head attention that SHARE the Value projection V, residual, LN, a GELU
   feed-forward network of width 1024, residual.
4. $\hat Y = \mathrm{Linear}(H_N)$ (Eq. 4), $\hat X = D_L^\top \hat Y$ (Eq. 2);
   $\hat X_{H+1:H+F}$ is the forecast.
5. Training loss = reconstruction + α · velocity–acceleration (Eqs. 15–19, `fst_loss`).

Coordinates: metres, local to the neck of the last history frame (see
`baselines.forecast_baselines`). The paper divides Kinect millimetres by 1000 for the same
reason: values of order 1 (Sec. 4.3).

Defaults are CPU-sized; the preset ``"paper"`` (`FstTransPredictor.from_preset`) gives the
paper's sizes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from baselines.base import PredictorConfig
from baselines.forecast_baselines.metrics import fde, mpjpe, mpjpe_per_frame
from baselines.forecast_baselines.motion import dct_matrix
from baselines.forecast_baselines.predictor import ForecastConfig, NetForecastPredictor
from baselines.registry import register
from human_models import N_JOINTS

__all__ = [
    "FstBlock",
    "FstTrans",
    "FstTransConfig",
    "FstTransPredictor",
    "SharedValueAttention",
    "dct_matrix",
    "fde",
    "fst_loss",
    "mpjpe",
    "mpjpe_per_frame",
    "reconstruction_loss",
    "velocity_acceleration",
    "velocity_acceleration_loss",
]


# ------------------------------------------------------------------------------------------------
# the network
# ------------------------------------------------------------------------------------------------
class SharedValueAttention(nn.Module):
    """Spatial and temporal multi-head attention sharing one Value projection (Eqs. 6–8, 12–14).

    Input Ĥ (B, L, J, d). Per head p (d_h = d / P):

    - A_S = Ĥ Q_S (Ĥ K_S)ᵀ / sqrt(d), per coefficient l: (J × J)            (Eq. 6)
    - A_T = Ĥ Q_T (Ĥ K_T)ᵀ / sqrt(d), per joint j: (L × L)                  (Eq. 7)
    - out = SM(A_T) SM(A_S) (Ĥ V): the spatial weights mix joints first, the temporal weights then
      mix coefficients (Eq. 8, read right to left); heads concatenated (Eq. 14).

    The scale is 1/sqrt(d) as Eqs. 6, 7 and 12 write it (the vanilla Transformer uses
    1/sqrt(d_h)). Q_S, K_S, Q_T, K_T, V are d × d without bias (Sec. 3.3 lists them as weight
    matrices), and there is no output projection: with W_1, W_2 that makes the paper's 7
    weight matrices per block. Dropout acts on the attention coefficient matrices (Sec. 4.3).
    """

    def __init__(self, d_model: int, n_heads: int, dropout: float) -> None:
        super().__init__()
        if d_model % n_heads:
            raise ValueError(f"d_model={d_model} must be divisible by n_heads={n_heads}")
        self.d_model, self.n_heads = d_model, n_heads
        self.q_s = nn.Linear(d_model, d_model, bias=False)
        self.k_s = nn.Linear(d_model, d_model, bias=False)
        self.q_t = nn.Linear(d_model, d_model, bias=False)
        self.k_t = nn.Linear(d_model, d_model, bias=False)
        self.v = nn.Linear(d_model, d_model, bias=False)  # the ONE Value projection, shared
        self.drop = nn.Dropout(dropout)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        b, n_tok, j, d = h.shape
        p = self.n_heads
        scale = 1.0 / math.sqrt(d)  # Eqs. 6, 7, 12

        def heads(lin: nn.Linear) -> torch.Tensor:
            return lin(h).view(b, n_tok, j, p, d // p)

        v = heads(self.v)  # Ĥ V
        a_s = torch.einsum("bljpe,blkpe->blpjk", heads(self.q_s), heads(self.k_s)) * scale
        s = self.drop(torch.softmax(a_s, dim=-1))  # SM(A_S): (B, L, P, J, J)
        u = torch.einsum("blpjk,blkpe->bljpe", s, v)  # SM(A_S) (Ĥ V)
        a_t = torch.einsum("bljpe,bmjpe->bjplm", heads(self.q_t), heads(self.k_t)) * scale
        t = self.drop(torch.softmax(a_t, dim=-1))  # SM(A_T): (B, J, P, L, L)
        out = torch.einsum("bjplm,bmjpe->bljpe", t, u)  # SM(A_T) SM(A_S) (Ĥ V)
        return out.reshape(b, n_tok, j, d)  # Concat over heads (Eq. 14)


class FstBlock(nn.Module):
    r"""One FST-Trans block (Eqs. 5–11).

    - $\hat H = \mathrm{LN}_1(H_{i-1})$ (Eq. 5)
    - $\hat H' = \mathrm{SM}(A_T)\,\mathrm{SM}(A_S)\,(\hat H V)$ (Eqs. 6–8)
    - $M = \mathrm{LN}_2(\hat H' + H_{i-1})$ (Eq. 9)
    - $\hat M = \mathrm{GELU}(M W_1 + b_1) W_2 + b_2$, width 1024 (Eq. 10)
    - $H_i = \hat M + H_{i-1}$ (Eq. 11)

    Eq. 11 reads "H_i = LN_2(M̂) + H_{i-1}" in the machine-converted text; the prose says only that
    "the output of feed forward neural network M̂ is added to the layer input H_{i-1}" and that the
    number of layer normalizations is halved (two per block, not three), so the second LN_2 is
    taken as a conversion artefact and left out.
    """

    def __init__(self, d_model: int, n_heads: int, d_ff: int, dropout: float) -> None:
        super().__init__()
        self.ln1 = nn.LayerNorm(d_model)
        self.attn = SharedValueAttention(d_model, n_heads, dropout)
        self.ln2 = nn.LayerNorm(d_model)
        self.ffn = nn.Sequential(
            nn.Linear(d_model, d_ff),  # W_1, b_1
            nn.GELU(),
            nn.Linear(d_ff, d_model),  # W_2, b_2
            nn.Dropout(dropout),  # on the FFN's output (cheaper on the CPU than on its hidden)
        )

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        a = self.attn(self.ln1(h))  # Eqs. 5–8
        m = self.ln2(a + h)  # Eq. 9
        return self.ffn(m) + h  # Eqs. 10–11


class FstTrans(nn.Module):
    """The FST-Trans network: padded sequence (B, H+F, J, 3) -> reconstructed sequence (B, H+F,
    J, 3), both in local metres.

    Args:
        n_frames: H + F.
        n_coeffs: L, DCT coefficients kept (Sec. 4.3: 20). Ignored when ``use_dct=False``.
        use_dct: False for the "w/o DCT" ablation (Table 7): the network works on the H + F
            frames directly (the basis is the identity, L = H + F).
        input_residual: add the input's coefficients Y to the prediction head's output, so the
            network predicts a correction of the padded (zero-velocity) sequence. Not in Eq. 4;
            LTD (Mao et al. 2019), whose DCT set-up the paper follows, does this, and it lets a
            small CPU-trained model start from the zero-velocity forecast. False = Eq. 4 as
            written.
        standardize: scale each coefficient (l, j, c) by statistics of the training windows
            (`set_standardization`) before the embedding, and the head's output by the spread of
            the coefficients it must predict. Not in the paper, which only converts Kinect
            millimetres to metres (Sec. 4.3): the DC coefficients are ~100× the high-frequency
            ones that carry the velocity, and without this the per-token layer norms drown the
            small ones (a CPU-sized model then learns little beyond zero velocity).

    Encoder and decoder (Fig. 2, not in the converted text): the first N // 2 blocks form the
    encoder, the rest the decoder; "skip-layer connections" are read as symmetric long skips:
    decoder block k receives the sum of the previous output and the output of encoder block
    N // 2 - 1 - k.
    """

    # buffers (`register_buffer`), declared for the type checker
    basis: torch.Tensor
    coef_mean: torch.Tensor
    coef_std: torch.Tensor
    out_mean: torch.Tensor
    out_std: torch.Tensor

    def __init__(
        self,
        n_frames: int,
        n_coeffs: int = 20,
        d_model: int = 256,
        n_layers: int = 4,
        n_heads: int = 8,
        d_ff: int = 1024,
        dropout: float = 0.2,
        use_dct: bool = True,
        input_residual: bool = True,
        standardize: bool = True,
    ) -> None:
        super().__init__()
        if use_dct:
            if not 1 <= n_coeffs <= n_frames:
                raise ValueError(f"n_coeffs must be in 1..{n_frames}, got {n_coeffs}")
            basis = dct_matrix(n_frames)[:n_coeffs]  # D_L (L, H+F)
        else:
            basis = np.eye(n_frames)
        n_tok = basis.shape[0]
        self.register_buffer("basis", torch.as_tensor(basis, dtype=torch.float32), False)
        self.input_residual = input_residual
        self.standardize = standardize
        # standardization statistics (L, J, 3): identity until `set_standardization`
        self.register_buffer("coef_mean", torch.zeros(n_tok, N_JOINTS, 3))
        self.register_buffer("coef_std", torch.ones(n_tok, N_JOINTS, 3))
        self.register_buffer("out_mean", torch.zeros(n_tok, N_JOINTS, 3))
        self.register_buffer("out_std", torch.ones(n_tok, N_JOINTS, 3))
        self.embed = nn.Linear(3, d_model)  # Eq. 3: Linear(Y)
        self.pos_joint = nn.Parameter(torch.zeros(N_JOINTS, d_model))  # E_S
        self.pos_time = nn.Parameter(torch.zeros(n_tok, d_model))  # E_T
        nn.init.normal_(self.pos_joint, std=0.02)
        nn.init.normal_(self.pos_time, std=0.02)
        self.blocks = nn.ModuleList(
            FstBlock(d_model, n_heads, d_ff, dropout) for _ in range(n_layers)
        )
        self.head = nn.Linear(d_model, 3)  # Eq. 4
        if input_residual:
            # start from the (low-passed) zero-velocity forecast: the head predicts a correction
            nn.init.zeros_(self.head.weight)
            nn.init.zeros_(self.head.bias)

    @torch.no_grad()
    def set_standardization(self, inputs: torch.Tensor, truth: torch.Tensor) -> None:
        """Set the coefficient statistics from padded inputs and true sequences (B, H+F, J, 3)
        (no-op unless ``standardize``). The head's output is scaled to the mean and spread of the
        true coefficients (or, with ``input_residual``, of their difference from the input's)."""
        if not self.standardize:
            return
        y = torch.einsum("lt,btjc->bljc", self.basis, inputs)
        target = torch.einsum("lt,btjc->bljc", self.basis, truth)
        if self.input_residual:
            target = target - y
        self.coef_mean.copy_(y.mean(0))
        self.coef_std.copy_(y.std(0).clamp_min(1e-4))  # floor: 0.1 mm
        self.out_mean.copy_(target.mean(0))
        self.out_std.copy_(target.std(0).clamp_min(1e-4))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = torch.einsum("lt,btjc->bljc", self.basis, x)  # Eq. 1, D_L X̃: (B, L, J, 3)
        yn = (y - self.coef_mean) / self.coef_std if self.standardize else y
        h = self.embed(yn) + self.pos_joint[None, None] + self.pos_time[None, :, None]  # Eq. 3
        n_enc = len(self.blocks) // 2
        skips: list[torch.Tensor] = []
        for i, blk in enumerate(self.blocks):
            if i >= len(self.blocks) - n_enc:  # decoder block with a symmetric skip
                h = h + skips[len(self.blocks) - 1 - i]
            h = blk(h)
            if i < n_enc:
                skips.append(h)
        y_hat = self.head(h)  # Eq. 4
        if self.standardize:
            y_hat = y_hat * self.out_std + self.out_mean
        if self.input_residual:
            y_hat = y_hat + y
        return torch.einsum("lt,bljc->btjc", self.basis, y_hat)  # Eq. 2, iDCT: D_Lᵀ Ŷ


# ------------------------------------------------------------------------------------------------
# losses (Eqs. 15–19)
# ------------------------------------------------------------------------------------------------
def reconstruction_loss(pred: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """Eq. 15: mean L2 distance over the H + F frames and J joints. (B, T, J, 3).

    The converted Eq. 15 shows a squared norm summed over "n = 1..N+F"; the prose calls it "the
    average L2 distance" and says MPJPE is "computed in the same way as the loss", so the norm
    is not squared; N+F is a typo for H+F.
    """
    return torch.linalg.vector_norm(pred - truth, dim=-1).mean()


def velocity_acceleration(x: torch.Tensor, eps: float = 0.0) -> torch.Tensor:
    r"""(B, T-2, J, 2) $c_{n,j} = (v_{n,j}, a_{n,j})$ for $n = 3..T$ (where both exist).

    $v_{n,j} = \lVert x_{n,j} - x_{n-1,j} \rVert_2$ (Eq. 16, a speed in metres per frame) and
    $a_{n,j} = v_{n,j} - v_{n-1,j}$ (Eq. 17). ``eps`` goes under the square root (see
    `velocity_acceleration_loss`).
    """
    v = torch.sqrt(((x[:, 1:] - x[:, :-1]) ** 2).sum(-1) + eps)  # (B, T-1, J)
    a = v[:, 1:] - v[:, :-1]  # (B, T-2, J)
    return torch.stack([v[:, 1:], a], dim=-1)


def velocity_acceleration_loss(pred: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """Eq. 18: mean L2 distance between predicted and true (velocity, acceleration) pairs over
    the frames where both are defined and the joints (not squared, as Eq. 15; see there).

    The velocity norm's gradient is undefined where a joint is still; a tiny ε under the root
    keeps training finite there without changing the loss by more than 1e-6 m.
    """
    eps = 1e-12
    d = velocity_acceleration(pred, eps) - velocity_acceleration(truth, eps)
    return torch.sqrt((d**2).sum(-1) + eps).mean() - math.sqrt(eps)


def fst_loss(pred: torch.Tensor, truth: torch.Tensor, alpha: float = 0.1) -> torch.Tensor:
    """Eq. 19: loss = loss_rec + α · loss_va (α = 0.1, Sec. 4.3). (B, H+F, J, 3), metres."""
    loss = reconstruction_loss(pred, truth)
    if alpha:
        loss = loss + alpha * velocity_acceleration_loss(pred, truth)
    return loss


# ------------------------------------------------------------------------------------------------
# the predictor
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FstTransConfig(ForecastConfig):
    """Options of `FstTransPredictor` (see also `ForecastConfig`: history, horizon, sigma_m...).

    CPU-sized defaults; the paper's values (Sec. 4.3) are in the comments and in
    the ``"paper"`` preset of `FstTransPredictor`.
    """

    n_coeffs: int = 20  # L = 20 (Sec. 4.3, Table 6)
    d_model: int = 32  # paper: 256 (Table 4)
    n_layers: int = 2  # paper: 4 (Table 5)
    n_heads: int = 4  # paper: 8
    # paper text: 1024 (Sec. 3.3, W_1 ∈ R^{d×1024}); but its parameter counts (Tables 2–5, e.g.
    # 1.852 M for d = 256, N = 4) are matched exactly by an FFN of width d (7 d² per block)
    d_ff: int = 128
    dropout: float = 0.2  # Sec. 4.3: attention coefficients and feed-forward network
    use_dct: bool = True  # False = the "w/o DCT" ablation (Table 7)
    input_residual: bool = True  # not in the paper (see `FstTrans`)
    standardize: bool = True  # not in the paper (see `FstTrans`)
    vel_acc_alpha: float = 0.1  # α of Eq. 19 (Sec. 4.3); 0 = the ablation of Table 8
    epochs: int = 24  # paper: 300 (CPU-sized; see docs/results_fst.md)
    batch_size: int = 64  # Sec. 4.3
    lr: float = 3e-3  # paper: 3e-4 (a few CPU epochs need a larger step)
    lr_gamma: float = 0.9  # Sec. 4.3: multistep decay rate γ = 0.9
    lr_decay_every: int = 1  # the paper gives no milestones; ours: every epoch
    seed: int = 0
    progress: bool = True  # tqdm bar over the epochs

    def __post_init__(self) -> None:
        super().__post_init__()
        n = self.history + self.horizon
        if self.use_dct and not 1 <= self.n_coeffs <= n:
            raise ValueError(f"n_coeffs must be in 1..history+horizon={n}, got {self.n_coeffs}")
        for name in ("d_model", "n_heads", "d_ff", "batch_size", "lr_decay_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.n_layers < 0 or self.epochs < 0:
            raise ValueError("n_layers and epochs must be >= 0")
        if self.d_model % self.n_heads:
            raise ValueError(f"d_model={self.d_model} must be divisible by n_heads={self.n_heads}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        if self.vel_acc_alpha < 0:
            raise ValueError(f"vel_acc_alpha must be >= 0, got {self.vel_acc_alpha}")
        if not self.lr > 0 or not 0 < self.lr_gamma <= 1:
            raise ValueError("lr must be > 0 and lr_gamma in (0, 1]")


@register
class FstTransPredictor(NetForecastPredictor):
    """FST-Trans as an intent predictor: forecasts the 13 joints (``Belief.forecast``, (F, 13, 3)
    metres, world frame) and derives ``Belief.probs`` from the forecast hand path (see
    `ForecastPredictor` for streaming, padding and missing joints).

    Example::

        pred = FstTransPredictor(epochs=3).fit(train)          # CPU defaults
        paper = FstTransPredictor.from_preset("paper")
    """

    name: ClassVar[str] = "fst_trans"
    config_cls: ClassVar[type[PredictorConfig]] = FstTransConfig
    config: FstTransConfig

    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        # small options for fast tests
        "tiny": {
            "history": 5,
            "horizon": 8,
            "n_coeffs": 6,
            "d_model": 8,
            "n_layers": 2,
            "n_heads": 2,
            "d_ff": 16,
            "epochs": 1,
            "progress": False,
        },
        # the paper's sizes and schedule (Sec. 4.3): H = 25, F = 100, L = 20, N = 4, d = 256,
        # 8 heads, FFN 1024, 300 epochs, batch 64, Adam lr 3e-4, γ = 0.9, α = 0.1, dropout 0.2
        # (the decay milestones are not given; every 10 epochs is our choice)
        "paper": {
            "history": 25,
            "horizon": 100,
            "n_coeffs": 20,
            "d_model": 256,
            "n_layers": 4,
            "n_heads": 8,
            "d_ff": 1024,
            "dropout": 0.2,
            "epochs": 300,
            "batch_size": 64,
            "lr": 3e-4,
            "lr_gamma": 0.9,
            "lr_decay_every": 10,
            "vel_acc_alpha": 0.1,
            "input_residual": False,
            "standardize": False,
        },
    }

    def _new_net(self) -> FstTrans:
        c = self.config
        return FstTrans(
            c.history + c.horizon,
            c.n_coeffs,
            c.d_model,
            c.n_layers,
            c.n_heads,
            c.d_ff,
            c.dropout,
            c.use_dct,
            c.input_residual,
            c.standardize,
        )

    def _loss_fn(self) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
        """Reconstruction + α · velocity–acceleration loss (Eqs. 15–19)."""
        alpha = self.config.vel_acc_alpha

        def loss_fn(pred: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
            return fst_loss(pred, truth, alpha)

        return loss_fn
