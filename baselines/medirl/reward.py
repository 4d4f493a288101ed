"""MEDIRL's reward network and its training (Mitra et al., Sec. III-A and Eqs. 1–2, after
Wulfmeier et al. 2015).

``r_G(s) = -softplus(g(f_G(s), ω))``, g a ReLU MLP; gradient ascent on ``log P(D | r) + log P(ω)``
with ``∂L/∂r = μ_D - E[μ]`` (expert minus expected state visitation frequencies, from
`baselines.medirl.mdp`) back-propagated through g; ``log P(ω)`` is a Gaussian prior (weight
decay). Training runs in torch, prediction in numpy (`reward_forward`) with the same weights.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from baselines.determinism import deterministic
from baselines.medirl.feature_maps import N_FEATURES
from baselines.medirl.mdp import (
    Grid,
    action_steps,
    expected_svf,
    expert_svf,
    soft_policy,
    soft_value_iteration,
)


def build_reward_net(hidden: tuple[int, ...]) -> Any:
    """The reward MLP in torch (float64): 4 features → hidden ReLU layers of widths `hidden` → 1
    output, initialised to a reward of about -2.1 per step."""
    import torch
    from torch import nn

    layers: list[nn.Module] = []
    width = N_FEATURES
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    out = nn.Linear(width, 1)
    layers.append(out)
    net = nn.Sequential(*layers).double()
    with torch.no_grad():
        # start with r = -softplus(2) ≈ -2.1 per step: the sum over paths converges from the
        # first iteration (5 actions × e^-2.1 < 1)
        out.bias.fill_(2.0)
        out.weight.mul_(0.1)
    return net


def reward_forward(weights: list[np.ndarray], feats: np.ndarray) -> np.ndarray:
    """The reward MLP in numpy: features (..., 4) in [0, 1] → reward (...) ≤ 0."""
    x = feats
    n = len(weights) // 2
    for k in range(n):
        x = x @ weights[2 * k].T + weights[2 * k + 1]
        if k < n - 1:
            x = np.maximum(x, 0.0)
    return -np.logaddexp(0.0, x[..., 0])


@dataclass(frozen=True)
class Demonstrations:
    """The expert data of MEDIRL per goal.

    Attributes:
        paths: per goal, the state sequences (cells) of its demonstrations.
        mu_d: (K, S) μ_D, visits per demonstration of each cell.
        starts: (K, S) distribution of the first cell.
        has_demo: (K,) goals with at least one demonstration.
        steps: per goal, (cells, actions) of its single-action steps (`action_steps`).
    """

    paths: list[list[np.ndarray]]
    mu_d: np.ndarray
    starts: np.ndarray
    has_demo: np.ndarray
    steps: list[tuple[np.ndarray, np.ndarray]]


def demonstrations(
    expert: list[np.ndarray],
    labels: np.ndarray,
    grid: Grid,
    goal: np.ndarray,
    succ: np.ndarray,
    *,
    forward: bool,
) -> Demonstrations:
    """The demonstrations of hand paths `expert` (each (T, 2), metres) reaching goals `labels`:
    each path's cells from where it enters the grid (the MDP covers the grid only), cut at its
    goal (`Grid.path_cells`; `forward`: forward-only reading)."""
    k = goal.shape[0]
    paths: list[list[np.ndarray]] = [[] for _ in range(k)]
    for p, g in zip(expert, labels, strict=True):
        inside = np.flatnonzero([grid.contains(q) for q in p])
        if inside.size:
            paths[g].append(grid.path_cells(p[inside[0] :], goal[g], forward=forward))
    mu_d = np.stack([expert_svf(pp, grid.n_states) for pp in paths])
    starts = np.zeros((k, grid.n_states))
    for g in range(k):
        for p in paths[g]:
            starts[g, p[0]] += 1.0
        starts[g] /= max(len(paths[g]), 1)
    has_demo = np.array([len(pp) > 0 for pp in paths])
    steps = [action_steps(pp, succ) for pp in paths]
    return Demonstrations(paths, mu_d, starts, has_demo, steps)


def irl_gradient(
    r: np.ndarray, succ: np.ndarray, goal: np.ndarray, demos: Demonstrations, horizon: int
) -> tuple[np.ndarray, float, float]:
    """(μ_D - E[μ] per goal (K, S), summed |μ_D - E[μ]|, mean expert log-likelihood
    Σ log π(a | s) per demonstration over its single-action steps) for rewards `r` (K, S)."""
    v = soft_value_iteration(r, succ, goal, horizon)
    pi = soft_policy(r, v, succ)
    grad = np.zeros_like(r)
    ll, n_demo = 0.0, 0
    for g in np.flatnonzero(demos.has_demo):
        mu = expected_svf(pi[g], succ, goal[g], demos.starts[g], horizon)
        grad[g] = demos.mu_d[g] - mu
        s0, a = demos.steps[g]
        ll += float(np.log(np.maximum(pi[g, s0, a], 1e-300)).sum())
        n_demo += len(demos.paths[g])
    return grad, float(np.abs(grad).sum()), ll / max(n_demo, 1)


@deterministic()
def train_reward(
    features: np.ndarray,
    succ: np.ndarray,
    goal: np.ndarray,
    demos: Demonstrations,
    *,
    hidden: tuple[int, ...],
    iterations: int,
    lr: float,
    weight_decay: float,
    horizon: int,
    seed: int,
    progress: bool,
) -> tuple[list[np.ndarray], np.ndarray, dict[str, list[float]]]:
    """MEDIRL (Eq. 2) on `features` (K, S, 4): `iterations` Adam steps of ``∂L/∂r = μ_D - E[μ]``.

    Returns the net's weights (float64 arrays), the rewards (K, S) they give, and the history
    ``{"svf_l1", "expert_loglik"}`` of every step plus the final weights.
    """
    import torch

    k, n_states = goal.shape
    torch.manual_seed(seed)
    net = build_reward_net(hidden)
    opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=weight_decay)
    x = torch.from_numpy(features.reshape(-1, N_FEATURES))
    hist: dict[str, list[float]] = {"svf_l1": [], "expert_loglik": []}
    it: Any = range(iterations)
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc="MEDIRL", leave=False)
    n_goals = max(int(demos.has_demo.sum()), 1)
    for _ in it:
        r_t = -torch.nn.functional.softplus(net(x)[:, 0]).reshape(k, n_states)
        grad, l1, ll = irl_gradient(r_t.detach().numpy(), succ, goal, demos, horizon)
        hist["svf_l1"].append(l1)
        hist["expert_loglik"].append(ll)
        loss = -(torch.from_numpy(grad) * r_t).sum() / n_goals
        opt.zero_grad()
        loss.backward()
        opt.step()
    weights = [p.detach().numpy().astype(np.float64).copy() for p in net.parameters()]
    r = reward_forward(weights, features)
    _, l1, ll = irl_gradient(r, succ, goal, demos, horizon)
    hist["svf_l1"].append(l1)
    hist["expert_loglik"].append(ll)
    return weights, r, hist
