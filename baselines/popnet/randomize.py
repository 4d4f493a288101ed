"""Domain randomization for `PopNet.pretrain`: synthesized people around the recorded population
in drawn copies of the scenes, with random trackers.

Each *set* is one `human_models.synthesis.synthesize` call (`set_recipe` draws its ingredients):

- a layout: every scene in turn, the first copy of each as built, the others drawn by
  `human_models.layouts.draw.draw_layout` with `PRETRAIN_RANGES` (wider than the suites' draws,
  which turn, stretch, move and raise a scene and move and resize its targets), and, in scenes
  without task sequences, half the time a random subset of the targets (`subset_targets`);
- people drawn from `recorded_population`: the ``recorded`` preset (fitted to the public
  recordings) with its between-person spreads scaled by 0.5–2 and its mean log speed shifted by
  up to ±`SPEED_MEAN_SHIFT`;
- a random tracker (`random_sensor`) or a built-in preset.

Set ``i`` uses synthesis seed ``seed + i`` and generator ``[seed, i]`` with ``seed >=``
`PRETRAIN_SEED`, clear of the leaderboard suites' public seeds (0, 1, 2:
`leaderboard.protocol.suites`), whose data and drawn layouts are the test data.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from human_models import LAYOUTS, Layout, ReachDataset, SensorPreset
from human_models.layouts.draw import DrawRanges, draw_layout
from human_models.population import RECORDED_POPULATION, Population
from human_models.sensors import SENSORS
from human_models.synthesis import synthesize

#: first synthesis seed of the pretraining sets (the suites use seeds 0, 1, 2)
PRETRAIN_SEED = 1_000_000
#: range of the scale of the recorded population's between-person spreads
SPREAD_RANGE = (0.5, 2.0)
#: largest shift of the recorded population's mean log speed factor: ±0.16 spans the default
#: population's mean (0) to twice the recorded one's (-0.16)
SPEED_MEAN_SHIFT = 0.16
#: the tracker rates drawn by `random_sensor`, Hz (the built-in presets run at 30 and 120)
RATES_HZ = (30.0, 60.0, 90.0, 120.0)
#: how far the drawn copies depart from their scene: every range covers the suites' draws
#: (`human_models.layouts.draw.DEFAULT_RANGES`) and popnet's former perturbations (turns ±0.3
#: rad, scales 0.85-1.2, radii 0.7-1.3)
PRETRAIN_RANGES = DrawRanges(
    turn_rad=0.45,
    stretch=(0.75, 1.2),
    shift_m=0.04,
    table_dz_m=0.06,
    target_jitter_m=0.02,
    radius_scale=(0.7, 1.3),
)
#: the people of the pretraining sets, in words (recorded in the checkpoint)
PEOPLE_TEXT = (
    f"recorded population, spreads x{SPREAD_RANGE[0]:g}-{SPREAD_RANGE[1]:g}, mean log speed "
    f"{RECORDED_POPULATION.log_speed_mean:g} ± {SPEED_MEAN_SHIFT:g}"
)


def subset_targets(layout: Layout, rng: np.random.Generator) -> Layout:
    """`layout` with a random subset of its targets (at least 2; at least 30 of hint_grid's
    176), in their order; a layout with task sequences is returned as it is."""
    k = layout.n_targets
    if layout.sequences:
        return layout
    n = int(rng.integers(min(30, k) if k > 30 else 2, k + 1))
    keep = np.sort(rng.choice(k, size=n, replace=False))
    return dataclasses.replace(
        layout,
        targets=layout.targets[keep],
        target_radius_m=np.asarray(layout.target_radius_m)[keep],
        target_names=tuple(layout.target_names[i] for i in keep),
        robot_goals=layout.robot_goals[keep],
    )


def random_layout(name: str, rng: np.random.Generator) -> Layout:
    """A drawn copy of scene `name` (`PRETRAIN_RANGES`), half the time with a random subset of
    its targets (`subset_targets`)."""
    layout = draw_layout(name, rng, PRETRAIN_RANGES)
    return subset_targets(layout, rng) if rng.uniform() < 0.5 else layout


def recorded_population(rng: np.random.Generator) -> Population:
    """The ``recorded`` preset with its spreads scaled by a draw of `SPREAD_RANGE` and its mean
    log speed factor shifted by a uniform draw of ±`SPEED_MEAN_SHIFT`."""
    pop = RECORDED_POPULATION.scaled(float(rng.uniform(*SPREAD_RANGE)))
    shift = float(rng.uniform(-SPEED_MEAN_SHIFT, SPEED_MEAN_SHIFT))
    return dataclasses.replace(pop, log_speed_mean=pop.log_speed_mean + shift)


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


@dataclass(frozen=True)
class SetRecipe:
    """The ingredients of one pretraining set (module docstring).

    Attributes:
        layout: the set's layout (a scene as built or a drawn copy).
        population: the people its subjects are drawn from.
        sensor: a built-in preset's name or a randomized tracker.
        seed: the synthesis seed (>= `PRETRAIN_SEED`).
    """

    layout: Layout
    population: Population
    sensor: str | SensorPreset
    seed: int


def set_recipe(
    i: int, *, seed: int = PRETRAIN_SEED, layouts: Sequence[str] | None = None, perturb: bool = True
) -> SetRecipe:
    """The ingredients of set `i` (module docstring): scene ``i mod len(layouts)`` (default:
    all), as built for its first set or when not `perturb`, else a drawn copy.

    Raises:
        ValueError: `seed` below `PRETRAIN_SEED` (the suites' seeds are test data).
    """
    if seed < PRETRAIN_SEED:
        raise ValueError(f"pretraining seeds start at {PRETRAIN_SEED:,} (the suites use 0, 1, 2)")
    names = list(layouts or LAYOUTS)
    rng = np.random.default_rng([seed, i])
    name = names[i % len(names)]
    layout = random_layout(name, rng) if perturb and i >= len(names) else LAYOUTS[name]
    sensor = random_sensor(rng) if rng.uniform() < 0.6 else str(rng.choice(list(SENSORS)))
    return SetRecipe(layout, recorded_population(rng), sensor, seed + i)


def population_sets(
    n_sets: int,
    *,
    seed: int = PRETRAIN_SEED,
    layouts: Sequence[str] | None = None,
    reaches_per_set: int = 150,
    subjects: int = 6,
    perturb: bool = True,
) -> Iterator[ReachDataset]:
    """`n_sets` synthesized datasets (`set_recipe`), about `reaches_per_set` reaches each (at
    least one per motion class), `subjects` people each."""
    for i in range(n_sets):
        r = set_recipe(i, seed=seed, layouts=layouts, perturb=perturb)
        yield synthesize(
            r.layout,
            n_per_class=max(1, round(reaches_per_set / r.layout.n_motion_classes)),
            subjects=subjects,
            sensor=r.sensor,  # type: ignore[arg-type]
            seed=r.seed,
            population=r.population,
        )
