"""Gymnasium registration of every scene, from the one scene table (`human_models.SCENES`)."""

from __future__ import annotations

import gymnasium as gym

from human_models.layouts import SCENES

#: Every env id, in the scene table's order.
ENV_IDS: tuple[str, ...] = tuple(s.env_id for s in SCENES)
#: env id -> layout name.
ENV_LAYOUTS: dict[str, str] = {s.env_id: s.layout for s in SCENES}
ENTRY_POINT = "reach_envs.env:ReachEnv"


def register_envs() -> None:
    """Register every id with a string entry point and ``layout=...`` kwargs (idempotent)."""
    for spec in SCENES:
        if spec.env_id in gym.registry:
            continue
        gym.register(id=spec.env_id, entry_point=ENTRY_POINT, kwargs={"layout": spec.layout})
