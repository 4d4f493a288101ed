"""Training and calibration of the `PopNet` network on encoded reaches (`stream.Example`).

Examples come in *groups* that share a layout (the same K), so a batch never pads targets. The
loss is the cross-entropy of the softmax over targets at `frames_per_reach` random frames of
every reach of a batch (early and late frames alike, so the belief is good throughout the reach).
Calibration fits one temperature T (logits / T) by minimizing the mean NLL over every frame of
the training reaches (Guo et al., "On calibration of modern neural networks", ICML 2017); the
weights stay frozen.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from scipy.optimize import minimize_scalar
from torch import nn

from baselines.determinism import deterministic
from baselines.popnet.net import PopNetModule
from baselines.popnet.stream import Example

#: log-temperature search interval of `fit_temperature`
LOG_T_BOUNDS = (-3.0, 3.0)


def _pad_ticks(batch: Sequence[Example]) -> torch.Tensor:
    n = max(len(e.x) for e in batch)
    x = np.zeros((len(batch), n, batch[0].x.shape[1]), dtype=np.float32)
    for j, e in enumerate(batch):
        x[j, : len(e.x)] = e.x
    return torch.from_numpy(x)


def batch_logits(net: PopNetModule, batch: Sequence[Example], frames: np.ndarray) -> torch.Tensor:
    """(B, M, K) logits of `batch` (one layout) at frame indices `frames` (B, M)."""
    h_all, _ = net.encode(_pad_ticks(batch))
    rows = np.arange(len(batch))[:, None]
    tick = np.stack([e.tick[f] for e, f in zip(batch, frames, strict=True)])
    h = h_all[torch.from_numpy(rows), torch.from_numpy(tick)]
    d = torch.from_numpy(np.stack([e.d[f] for e, f in zip(batch, frames, strict=True)]))
    v = torch.from_numpy(np.stack([e.v[f] for e, f in zip(batch, frames, strict=True)]))
    t0 = torch.from_numpy(np.stack([e.t0 for e in batch]))[:, None].expand(-1, d.shape[1], -1, -1)
    return net.score(h, t0, d, v)


@deterministic()
def train_network(
    net: PopNetModule,
    groups: Sequence[Sequence[Example]],
    *,
    steps: int,
    batch_size: int,
    frames_per_reach: int,
    lr: float,
    seed: int,
    progress: bool = False,
) -> list[float]:
    """Adam on the cross-entropy (module docstring) for `steps` steps; a group is drawn with
    probability proportional to its size. Returns the loss of every step."""
    from tqdm.auto import tqdm

    groups = [g for g in groups if len(g) > 0]
    if not groups:
        raise ValueError("no training reach with a valid hand frame; check the dataset")
    rng = np.random.default_rng(seed)
    sizes = np.array([len(g) for g in groups], dtype=np.float64)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: 0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * min(s / steps, 1.0)))
    )
    net.train()
    losses = []
    for _ in tqdm(range(steps), desc="popnet", disable=not progress, leave=False):
        g = groups[int(rng.choice(len(groups), p=sizes / sizes.sum()))]
        idx = rng.choice(len(g), size=min(batch_size, len(g)), replace=False)
        batch = [g[i] for i in idx]
        frames = np.stack([rng.integers(0, len(e.tick), frames_per_reach) for e in batch])
        logits = batch_logits(net, batch, frames)
        labels = torch.tensor([e.label for e in batch])[:, None].expand(-1, frames.shape[1])
        loss = nn.functional.cross_entropy(logits.reshape(-1, logits.shape[-1]), labels.reshape(-1))
        opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        sched.step()
        losses.append(float(loss.item()))
    net.eval()
    return losses


def all_frame_logits(
    net: PopNetModule, examples: Sequence[Example], batch_size: int = 64
) -> list[tuple[np.ndarray, int]]:
    """(F, K) logits at every frame of every example, with its label (one layout)."""
    out: list[tuple[np.ndarray, int]] = []
    with torch.inference_mode():
        for b0 in range(0, len(examples), batch_size):
            batch = list(examples[b0 : b0 + batch_size])
            f_max = max(len(e.tick) for e in batch)
            frames = np.stack([np.minimum(np.arange(f_max), len(e.tick) - 1) for e in batch])
            logits = batch_logits(net, batch, frames).numpy().astype(np.float64)
            out.extend((logits[j, : len(e.tick)], e.label) for j, e in enumerate(batch))
    return out


def nll_at_temperature(logits: np.ndarray, labels: np.ndarray, temperature: float) -> float:
    """Mean −log softmax(logits / T)[label] over the rows of `logits` (N, K)."""
    z = logits / temperature
    z = z - z.max(axis=1, keepdims=True)
    logz = np.log(np.exp(z).sum(axis=1))
    return float(np.mean(logz - z[np.arange(len(z)), labels]))


def fit_temperature(per_reach: Sequence[tuple[np.ndarray, int]]) -> float:
    """The temperature T minimizing the mean NLL over every frame of `per_reach` ((F, K)
    logits and the label of each reach; K may differ between reaches), by a bounded search of
    log T in `LOG_T_BOUNDS`."""
    if not per_reach:
        raise ValueError("no frame to calibrate on; the dataset has no valid hand frame")
    by_k: dict[int, tuple[list[np.ndarray], list[np.ndarray]]] = {}
    for lg, y in per_reach:
        rows, labels = by_k.setdefault(lg.shape[1], ([], []))
        rows.append(lg)
        labels.append(np.full(len(lg), y))
    parts = [(np.concatenate(r), np.concatenate(y)) for r, y in by_k.values()]
    n = sum(len(y) for _, y in parts)

    def loss(log_t: float) -> float:
        t = math.exp(log_t)
        return sum(nll_at_temperature(lg, y, t) * len(y) for lg, y in parts) / n

    res = minimize_scalar(loss, bounds=LOG_T_BOUNDS, method="bounded")
    return float(math.exp(res.x))
