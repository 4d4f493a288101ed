"""The training loop the torch forecasters share (Adam, multi-step decay) and their weights as
numpy arrays for checkpoints."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch
from torch import nn

from baselines.determinism import deterministic


@runtime_checkable
class Standardized(Protocol):
    """A network that standardizes with data statistics (`FstTrans`), set before training."""

    def set_standardization(self, inputs: torch.Tensor, truth: torch.Tensor) -> None: ...


def joint_mpjpe_loss(pred: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """Mean L2 distance over every frame and joint (LTD's training loss). (B, T, J, 3)."""
    return torch.linalg.vector_norm(pred - truth, dim=-1).mean()


@deterministic()
def train_forecaster(
    net: nn.Module,
    windows: np.ndarray,
    *,
    history: int,
    epochs: int,
    batch_size: int,
    lr: float,
    lr_gamma: float,
    lr_decay_every: int,
    seed: int,
    loss_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    progress: bool = True,
    desc: str = "train",
    max_steps: int | None = None,
) -> list[float]:
    """Train ``net`` (padded history (B, H+F, J, 3) -> full sequence (B, H+F, J, 3)) with Adam on
    local-coordinate windows; returns the mean training loss of every epoch (or, with
    ``max_steps``, of every step). Learning rate times ``lr_gamma`` every ``lr_decay_every``
    epochs (a multi-step schedule). Shuffling comes from ``seed``; call inside a seeded
    `torch.random.fork_rng` for deterministic dropout and initialization.
    """
    from tqdm.auto import tqdm

    if len(windows) == 0:
        raise ValueError(
            "no training windows: the dataset's motions are empty or all NaN; check the data"
        )
    if len(windows) == 1:  # batch norm needs two samples per batch
        windows = np.concatenate([windows, windows])
    truth_all = torch.as_tensor(windows, dtype=torch.float32)
    hist = truth_all[:, :history]
    inp_all = torch.cat([hist, hist[:, -1:].expand(-1, windows.shape[1] - history, -1, -1)], 1)
    if isinstance(net, Standardized):  # data statistics, before the first step
        net.set_standardization(inp_all, truth_all)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    milestones = list(range(lr_decay_every, max(epochs, 1), lr_decay_every))
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=milestones, gamma=lr_gamma)
    rng = np.random.default_rng(seed)
    losses: list[float] = []
    net.train()
    steps = 0
    bar = tqdm(range(epochs), desc=desc, disable=not progress, leave=False)
    for _ in bar:
        order = rng.permutation(len(windows))
        total, count = 0.0, 0
        for s in range(0, len(order), batch_size):
            idx = torch.as_tensor(order[s : s + batch_size])
            if len(idx) == 1 and batch_size > 1:
                continue  # a batch of one breaks batch norm (LTD) in training mode
            opt.zero_grad()
            loss = loss_fn(net(inp_all[idx]), truth_all[idx])
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
            count += len(idx)
            steps += 1
            if max_steps is not None:
                losses.append(float(loss.detach()))
                if steps >= max_steps:
                    break
        sched.step()
        if max_steps is None:
            losses.append(total / count)
        bar.set_postfix(loss=f"{total / count:.4f}")
        if max_steps is not None and steps >= max_steps:
            break
    net.eval()
    return losses


def state_to_numpy(net: nn.Module) -> dict[str, np.ndarray]:
    """The module's state dict as numpy arrays (exact copies, for checkpoints)."""
    return {k: v.detach().cpu().numpy().copy() for k, v in net.state_dict().items()}


def numpy_to_state(net: nn.Module, weights: dict[str, Any]) -> None:
    """Load `state_to_numpy` output into ``net`` (strict: every key must match)."""
    sd = {k: torch.from_numpy(np.asarray(v).copy()) for k, v in weights.items()}
    net.load_state_dict(sd, strict=True)
