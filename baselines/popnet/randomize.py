"""Domain randomization for `PopNet.pretrain`: synthesized populations in perturbed scenes with
random trackers.

Each *set* is one `human_models.synthesis.synthesize` call: a layout of `human_models.layouts`
(every layout in turn; the first copy of each as it is, the others perturbed by
`perturb_layout`), people drawn from a `human_models.population.Population` with a random
between-person spread, and a random tracker (`random_sensor`). Set ``i`` uses synthesis seed
``seed + i``; the default `PRETRAIN_SEED` keeps clear of the leaderboard suites' public seeds
(0, 1, 2: `leaderboard.protocol.suites`), whose data are the test data.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Sequence

import numpy as np

from human_models import LAYOUTS, Layout, ReachDataset, SensorPreset
from human_models.body.vectors import rot_z
from human_models.sensors import SENSORS
from human_models.synthesis import synthesize

#: first synthesis seed of the pretraining sets (the suites use seeds 0, 1, 2)
PRETRAIN_SEED = 1_000_000
#: range of the between-person spread of a set's population (1 = the published spreads)
SPREAD_RANGE = (0.5, 2.0)
#: the tracker rates drawn by `random_sensor`, Hz (the built-in presets run at 30 and 120)
RATES_HZ = (30.0, 60.0, 90.0, 120.0)


def perturb_layout(layout_name: str, rng: np.random.Generator) -> Layout:
    """A copy of layout `layout_name` with its targets turned (±0.3 rad) and scaled (0.85–1.2)
    about the person's place, each moved by 1.5 cm (std, horizontal), their radii scaled
    (0.7–1.3) and, for layouts without task sequences, a random subset of at least 2 (30 of
    hint_grid's 176) targets kept. The name (and so the scene rules) stays."""
    lay = LAYOUTS[layout_name]
    k = lay.n_targets
    centre = lay.human_bases.mean(axis=0)
    centre[2] = 0.0
    rot = rot_z(float(rng.uniform(-0.3, 0.3)))
    scale = np.array([*([float(rng.uniform(0.85, 1.2))] * 2), 1.0])
    targets = centre + ((lay.targets - centre) * scale) @ rot.T
    targets[:, :2] += rng.normal(0.0, 0.015, size=(k, 2))
    radius = lay.target_radius_m * rng.uniform(0.7, 1.3, size=k)
    keep = np.arange(k)
    if not lay.sequences and rng.uniform() < 0.5:
        n = int(rng.integers(min(30, k) if k > 30 else 2, k + 1))
        keep = np.sort(rng.choice(k, size=n, replace=False))
    return dataclasses.replace(
        lay,
        targets=targets[keep],
        target_radius_m=radius[keep],
        target_names=tuple(lay.target_names[i] for i in keep),
        robot_goals=lay.robot_goals[keep],
    )


def random_sensor(rng: np.random.Generator) -> SensorPreset:
    """A tracker between the built-in presets: each error term drawn between the cleanest and
    the noisiest preset's (`human_models.sensors`), at a rate of `RATES_HZ`."""
    presets = [p for name, p in SENSORS.items() if name != "none"]

    def draw(field: str) -> float:
        vals = [float(getattr(p, field)) for p in presets]
        return float(rng.uniform(min(vals), max(vals)))

    return SensorPreset(
        name="randomized",
        rate_hz=float(rng.choice(RATES_HZ)),
        noise_std_m=draw("noise_std_m"),
        drift_std_m=draw("drift_std_m"),
        dropout_rate=draw("dropout_rate"),
        dropout_mean_frames=max(draw("dropout_mean_frames"), 1.0),
        spike_rate=draw("spike_rate"),
        spike_std_m=draw("spike_std_m"),
        description="randomized between the built-in presets (popnet pretraining)",
    )


def population_sets(
    n_sets: int,
    *,
    seed: int = PRETRAIN_SEED,
    layouts: Sequence[str] | None = None,
    reaches_per_set: int = 150,
    subjects: int = 6,
    perturb: bool = True,
) -> Iterator[ReachDataset]:
    """`n_sets` synthesized datasets (module docstring), cycling through `layouts` (default:
    all); about `reaches_per_set` reaches each (at least one per target)."""
    names = list(layouts or LAYOUTS)
    for i in range(n_sets):
        rng = np.random.default_rng([seed, i])
        name = names[i % len(names)]
        layout = perturb_layout(name, rng) if perturb and i >= len(names) else LAYOUTS[name]
        n_classes = layout.n_motion_classes
        sensor = random_sensor(rng) if rng.uniform() < 0.6 else str(rng.choice(list(SENSORS)))
        spread = float(rng.uniform(*SPREAD_RANGE))
        yield synthesize(
            layout,
            n_per_class=max(1, round(reaches_per_set / n_classes)),
            subjects=subjects,
            sensor=sensor,  # type: ignore[arg-type]
            seed=seed + i,
            population=spread,
        )
