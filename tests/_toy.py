"""Toy reaches for fast tests of the predictors (minimum-jerk paths with jitter; no synthesis
module needed). Not a realistic human model — `human_models.synthesis` is."""

from __future__ import annotations

import numpy as np

from human_models import ReachDataset, ReachTrajectory, get_layout


def toy_reach(
    layout,
    start: int,
    target: int,
    rng: np.random.Generator,
    rate_hz: float = 60.0,
    subject: str = "s0",
    noise_m: float = 0.002,
) -> ReachTrajectory:
    """One minimum-jerk reach from (jittered) start `start` to (jittered) target `target`,
    with a random sideways bow and duration, hand z lifted mid-reach; joints/angles absent,
    arm_angles a smooth function of the hand (so 'arm' features can be exercised)."""
    s = layout.starts[max(start, 0)] + rng.normal(0, 0.01, 3) * [1, 1, 0.3]
    g = layout.targets[target] + rng.normal(0, 0.008, 3) * [1, 1, 0.3]
    dur = rng.uniform(0.8, 1.2)
    t = np.arange(0.0, dur, 1.0 / rate_hz)
    tau = t / t[-1]
    mj = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    path = s + mj[:, None] * (g - s)
    d = g - s
    side = np.array([-d[1], d[0], 0.0]) / (np.linalg.norm(d[:2]) + 1e-9)
    bow = rng.normal(0.0, 0.02)
    path = (
        path
        + (np.sin(np.pi * mj) * bow)[:, None] * side
        + (np.sin(np.pi * mj) * 0.08)[:, None] * [0, 0, 1]
    )
    hand = path + rng.normal(0, noise_m, path.shape)
    ang = np.column_stack(
        [
            hand[:, 0],
            hand[:, 1],
            hand[:, 2],
            hand[:, 0] * hand[:, 1],
            np.sin(hand[:, 1]),
            np.cos(hand[:, 0]),
        ]
    )
    return ReachTrajectory(
        t=t,
        hand=hand,
        arm_angles=ang,
        target=target,
        start=-1 if layout.free_start else start,
        subject=subject,
        layout=layout.name,
        meta={"rate_hz": rate_hz, "source": "toy"},
    )


def toy_dataset(
    name: str = "sort_bins",
    n_per_class: int = 6,
    seed: int = 0,
    rate_hz: float = 60.0,
    targets: list[int] | None = None,
) -> ReachDataset:
    """`n_per_class` toy reaches per motion class of layout `name`."""
    layout = get_layout(name)
    rng = np.random.default_rng(seed)
    starts = [-1] if layout.free_start else range(layout.n_starts)
    trajs = []
    for s in starts:
        for k in targets if targets is not None else range(layout.n_targets):
            for i in range(n_per_class):
                trajs.append(toy_reach(layout, s, k, rng, rate_hz, subject=f"s{i % 3}"))
    return ReachDataset(trajs, layout, {"source": "toy", "seed": seed})
