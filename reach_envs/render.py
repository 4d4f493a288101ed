"""Rendering tools: an episode as a GIF, and one PNG frame per scene (for the README)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

import gymnasium as gym
import numpy as np

from reach_envs.registration import ENV_IDS, ENV_LAYOUTS

Policy = Literal["oracle", "wait", "random"]
POLICIES: tuple[str, ...] = ("oracle", "wait", "random")


def _check(env_id: str, policy: str) -> None:
    if env_id not in ENV_IDS:
        raise ValueError(f"unknown env id {env_id!r}; expected one of {ENV_IDS}")
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; expected one of {POLICIES}")


def render_episode(
    env_id: str,
    out_path: str | os.PathLike[str],
    seed: int = 0,
    policy: Policy = "oracle",
    fps: float | None = None,
    size: tuple[int, int] = (480, 360),
    every: int | None = None,
) -> Path:
    """Run one episode and write it as an animated GIF.

    Args:
        env_id: one of `ENV_IDS`.
        policy: ``oracle`` (correct commit at the first step), ``wait`` (never commits) or
            ``random`` (a random commit at a random step).
        fps: GIF frame rate (default: about 15 frames per second of simulated time).
        every: render every n-th env step (default: chosen so the GIF runs near real time).
    Returns:
        the written path.
    """
    import imageio.v2 as imageio

    _check(env_id, policy)
    env = gym.make(env_id, render_mode="rgb_array", render_size=size)
    try:
        u = env.unwrapped
        rate = u.rate_hz
        every = every or max(1, round(rate / 15.0))
        fps = fps or rate / every
        rng = np.random.default_rng(seed)
        env.reset(seed=seed)
        commit_at = int(rng.integers(0, max(2, u.n_frames // 2)))
        wrong = int(rng.integers(1, env.action_space.n))
        frames = [env.render()]
        k, done = 0, False
        while not done:
            if policy == "oracle":
                a = u.oracle_action() if k == 0 else 0
            elif policy == "random":
                a = wrong if k == commit_at else 0
            else:
                a = 0
            _, _, te, tr, _ = env.step(a)
            k += 1
            done = te or tr
            if k % every == 0 or done:
                frames.append(env.render())
    finally:
        env.close()
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(out, frames, duration=1.0 / fps, loop=0)
    return out


def write_scene_frames(
    out_dir: str | os.PathLike[str] = "docs/scenes",
    seed: int = 0,
    size: tuple[int, int] = (480, 360),
) -> list[Path]:
    """One PNG per scene, ``<out_dir>/<layout>.png``: mid-reach, with an oracle commit."""
    import imageio.v2 as imageio

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for env_id in ENV_IDS:
        env = gym.make(env_id, render_mode="rgb_array", render_size=size)
        try:
            u = env.unwrapped
            env.reset(seed=seed)
            env.step(u.oracle_action())
            for _ in range(max(1, int(0.6 * u.n_frames))):
                _, _, te, tr, _ = env.step(0)
                if te or tr:
                    break
            path = out / f"{ENV_LAYOUTS[env_id]}.png"
            imageio.imwrite(path, env.render())
            paths.append(path)
        finally:
            env.close()
    return paths
