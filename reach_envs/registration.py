"""Gymnasium registration of every scene, from the one scene table (`human_models.SCENES`).

Each id's spec carries:

- ``max_episode_steps`` (`episode_step_bound`): an upper bound of the env's own episode length
  with the default arguments, so Gymnasium's ``TimeLimit`` never ends an episode before the env
  does (the end-of-episode reward terms would be lost). It is the longest reach the env can
  synthesize in the scene (`longest_reach_s`) plus ``max_hold_s``, in steps of the fastest
  sensor preset (any ``sensor=`` keeps within it). An episode that could outlast the bound (a
  recorded dataset of longer reaches, a larger ``max_hold_s``) warns when it is made
  (`EpisodeLimitWarning`), naming the ``max_episode_steps=`` to pass to ``gym.make``.
- ``reward_threshold`` (`REWARD_THRESHOLD`, the same for every scene: the rewards are the
  same): 80 % of the best return of the default weights, a correct commit at the reach's first
  frame without conflict, re-commit or workload (``correct + early`` = 1.5), i.e. 1.2.

Every scene also has a flat variant, ``ReachEnvs/<Scene>Flat-v0`` (`FLAT_ENV_IDS`,
`flat_env_id`): the same env with ``flatten=True``, whose observation is one 1-D ``Box`` (the
Dict's values concatenated in key order), as SB3's MLP policies and RL Baselines3 Zoo take it
without a wrapper; same spec limits, same episodes for a seed.
"""

from __future__ import annotations

import math

import gymnasium as gym

from human_models.layouts import SCENES, Layout, get_layout
from human_models.reach_bounds import longest_reach_s
from human_models.sensors import SENSORS
from reach_envs.task import DEFAULT_MAX_HOLD_S, DEFAULT_REWARD_WEIGHTS, CommitRecord, end_terms

#: Every env id, in the scene table's order.
ENV_IDS: tuple[str, ...] = tuple(s.env_id for s in SCENES)
ENTRY_POINT = "reach_envs.env:ReachEnv"


def flat_env_id(env_id: str) -> str:
    """The flat variant of `env_id`: ``ReachEnvs/Handover-v0`` -> ``ReachEnvs/HandoverFlat-v0``."""
    name, sep, version = env_id.rpartition("-v")
    if not sep or not version.isdigit():
        raise ValueError(f"{env_id!r} is not an id of the form Namespace/Name-vN")
    return f"{name}Flat-v{version}"


#: The flat variant of every id (``flatten=True``: a 1-D ``Box`` observation), same order.
FLAT_ENV_IDS: tuple[str, ...] = tuple(flat_env_id(i) for i in ENV_IDS)
#: env id (and its flat variant) -> layout name.
ENV_LAYOUTS: dict[str, str] = {
    **{s.env_id: s.layout for s in SCENES},
    **{flat_env_id(s.env_id): s.layout for s in SCENES},
}

#: Fraction of the best return (`REWARD_THRESHOLD`).
REWARD_THRESHOLD_FRACTION = 0.8
#: The spec's ``reward_threshold``: `REWARD_THRESHOLD_FRACTION` of ``correct + early`` (the
#: return of a correct commit at the first frame, nothing lost to conflict, re-commit or TI),
#: from the env's own end terms.
_BEST = end_terms(CommitRecord(0, 0.0, 1), 0, 1.0, DEFAULT_REWARD_WEIGHTS)
_BEST_RETURN = _BEST.correct + _BEST.early
REWARD_THRESHOLD = round(REWARD_THRESHOLD_FRACTION * _BEST_RETURN, 6)


class EpisodeLimitWarning(UserWarning):
    """An env's episodes can outlast the ``max_episode_steps`` registered for its id: with
    ``gym.make``'s ``TimeLimit`` at that value they would be cut before their end rewards."""


def step_rate_hz(layout: Layout | str) -> float:
    """The fastest env step rate (Hz) of `layout`: the fastest sensor preset, or the layout's
    rate (a preset of rate 0 keeps the layout's clock)."""
    lay = get_layout(layout)
    return max([float(lay.rate_hz)] + [float(s.rate_hz) for s in SENSORS.values()])


def steps_of(reach_s: float, max_hold_s: float, rate_hz: float) -> int:
    """The most steps of an episode of a reach of `reach_s` s at `rate_hz`: it ends by
    truncation at the latest, at the first step k with k / rate >= reach + `max_hold_s` (the
    env's rule, `ReachEnv._episode_end`)."""
    return math.ceil((reach_s + max_hold_s - 1e-9) * rate_hz)


def episode_step_bound(
    layout: Layout | str, max_hold_s: float = DEFAULT_MAX_HOLD_S, rate_hz: float | None = None
) -> int:
    """Upper bound of the steps of an episode of synthesized reaches in `layout` at `rate_hz`
    (default `step_rate_hz`: the registered ``max_episode_steps``): `steps_of` the longest
    reach (`longest_reach_s`, plus half a frame: a reach has a whole number of frames) and
    `max_hold_s`."""
    rate = rate_hz or step_rate_hz(layout)
    return steps_of(longest_reach_s(layout) + 0.5 / rate, max_hold_s, rate)


def registered_step_limit(layout: Layout) -> int | None:
    """The ``max_episode_steps`` registered for `layout`'s env id (None without one)."""
    env_id = layout.env_id
    return gym.registry[env_id].max_episode_steps if env_id in gym.registry else None


def register_envs() -> None:
    """Register every id and its flat variant with a string entry point, ``layout=...`` kwargs
    (the flat one with ``flatten=True``), its ``max_episode_steps`` and ``reward_threshold``
    (idempotent)."""
    for spec in SCENES:
        ids = {spec.env_id: {}, flat_env_id(spec.env_id): {"flatten": True}}
        todo = [(env_id, extra) for env_id, extra in ids.items() if env_id not in gym.registry]
        limit = episode_step_bound(spec.layout) if todo else 0
        for env_id, extra in todo:
            gym.register(
                id=env_id,
                entry_point=ENTRY_POINT,
                kwargs={"layout": spec.layout, **extra},
                max_episode_steps=limit,
                reward_threshold=REWARD_THRESHOLD,
            )
