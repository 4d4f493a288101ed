"""Rendering tools: an episode as a GIF (a scripted policy, or any policy acting in a stack
around an ``rgb_array`` env), and one PNG frame per scene (for the README)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, cast

import gymnasium as gym

from human_models.fileio import atomic_open
from reach_envs.policies import SCRIPTED_POLICIES, Policy, ScriptedPolicy
from reach_envs.recording import StepRecorder, run_episode, under_stack
from reach_envs.registration import ENV_IDS, ENV_LAYOUTS

if TYPE_CHECKING:
    import numpy as np

    from reach_envs.env import ReachEnv

#: The policies `render_episode` runs by name (`reach_envs.policies.SCRIPTED_POLICIES`).
POLICIES: tuple[str, ...] = SCRIPTED_POLICIES
#: About this many GIF frames per second of simulated time (by default).
GIF_FPS = 15.0


def _check(env_id: str, policy: str) -> None:
    if env_id not in ENV_IDS:
        raise ValueError(f"unknown env id {env_id!r}; expected one of {ENV_IDS}")
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; expected one of {POLICIES}")


def render_episode(
    env_id: str,
    out_path: str | os.PathLike[str],
    seed: int = 0,
    policy: str = "oracle",
    fps: float | None = None,
    size: tuple[int, int] = (480, 360),
    every: int | None = None,
) -> Path:
    """Run one episode of a scripted policy and write it as an animated GIF.

    Args:
        env_id: one of `ENV_IDS`.
        policy: ``oracle`` (correct commit at the first step), ``wait`` (never commits) or
            ``random`` (a random commit at a random step); `reach_envs.policies`.
        fps: GIF frame rate (default: about 15 frames per second of simulated time).
        every: render every n-th env step (default: chosen so the GIF runs near real time).
    Returns:
        the written path.
    """
    _check(env_id, policy)
    env = gym.make(env_id, render_mode="rgb_array", render_size=size)
    try:
        return render_policy(env, ScriptedPolicy(policy, env, seed), out_path, seed, fps, every)
    finally:
        env.close()


def render_policy(
    stack: gym.Env,
    policy: Policy,
    out_path: str | os.PathLike[str],
    seed: int = 0,
    fps: float | None = None,
    every: int | None = None,
) -> Path:
    """Run one episode of `policy` acting in `stack` (an env of ``render_mode="rgb_array"``,
    or wrappers around one, e.g. a trained run's stack) and write the env's frames (every
    `every`-th env step) as an animated GIF at `fps`; returns the written path."""
    import imageio.v2 as imageio

    base = cast("ReachEnv", stack.unwrapped)
    if getattr(base, "render_mode", None) != "rgb_array":
        raise ValueError("render_policy needs an env made with render_mode='rgb_array'")
    rate = float(base.rate_hz)
    every = every or max(1, round(rate / GIF_FPS))
    fps = fps or rate / every
    recorders: list[StepRecorder] = []

    def tap(env: gym.Env) -> gym.Env:
        recorders.append(StepRecorder(env, render_every=every))
        return recorders[-1]

    top = under_stack(stack, tap)
    run_episode(top, policy, seed=seed)
    out = Path(out_path)
    with atomic_open(out) as fh:
        frames = recorders[0].episode.frames
        # imageio types the images as list[ArrayLike], invariant: a list of arrays is one
        imageio.mimsave(fh, frames, format="GIF", duration=1.0 / fps, loop=0)  # type: ignore[arg-type]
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
            u = cast("ReachEnv", env.unwrapped)
            env.reset(seed=seed)
            env.step(u.oracle_action())
            for _ in range(max(1, int(0.6 * u.n_frames))):
                _, _, te, tr, _ = env.step(0)
                if te or tr:
                    break
            path = out / f"{ENV_LAYOUTS[env_id]}.png"
            with atomic_open(path) as fh:
                # render_mode="rgb_array": render() is one (h, w, 3) image
                imageio.imwrite(fh, cast("np.ndarray", env.render()), format="PNG")
            paths.append(path)
        finally:
            env.close()
    return paths
