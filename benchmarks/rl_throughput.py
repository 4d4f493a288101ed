"""Training throughput of PPO on a reach-envs scene: env steps per second with 1 and 2 envs, with
and without the PFT belief wrapper (`baselines.rl.make_env_stack`), with and without action
repeat, medians of repeats, and the ratio to the bare env's step rate (random actions, one
process) measured in the same run.

    nice -n 10 python benchmarks/rl_throughput.py --env ReachEnvs/Handover-v0 --repeats 3

With action repeat r, one PPO decision plays r env steps: the rate counts r env steps per
decision, the unit of the bare env's rate (a decision that ends an episode plays fewer, so
this is at most r − 1 steps per episode too high).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np
import torch


def bare_rate(env_id: str, steps: int) -> float:
    """Env steps/s of ``gym.make(env_id, flatten=True)`` with random actions (one process)."""
    import gymnasium as gym

    import reach_envs  # noqa: F401

    env = gym.make(env_id, flatten=True)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
        if term or trunc:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def ppo_rate(
    env_id: str, predictor_path: str | None, n_envs: int, steps: int, repeat: int = 1
) -> float:
    """PPO training env steps/s (rollouts + updates) with `n_envs` envs (SubprocVecEnv if > 1),
    `repeat` env steps per decision."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from baselines.rl import make_env_stack

    # the stack `reach-envs train` builds: with a predictor, belief-ranked actions
    actions = "targets" if predictor_path is None else "top"
    factory = partial(make_env_stack, env_id, {"flatten": True}, predictor_path, repeat, actions)
    venv = make_vec_env(
        factory, n_envs=n_envs, seed=0, vec_env_cls=SubprocVecEnv if n_envs > 1 else DummyVecEnv
    )
    model = PPO("MlpPolicy", venv, n_steps=512 // n_envs, batch_size=128, seed=0, device="cpu")
    model.learn(512)  # warm-up: processes started, first rollout done
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    rate = repeat * steps / (time.perf_counter() - t0)
    venv.close()
    return rate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="ReachEnvs/Handover-v0")
    p.add_argument("--steps", type=int, default=3072, help="timed PPO steps per repeat")
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    torch.set_num_threads(1)

    from baselines.rl import fit_predictor

    with tempfile.TemporaryDirectory() as tmp:
        ckpt = str(fit_predictor(args.env, "pft", n_per_class=10).save(Path(tmp) / "pft.npz"))
        ref = statistics.median(bare_rate(args.env, args.steps) for _ in range(args.repeats))
        print(f"{args.env}: bare env, random actions, 1 process: {ref:8.0f} steps/s (reference)")
        print(
            f"{'wrapper':8s} {'n_envs':>6s} {'repeat':>6s} {'steps/s':>9s} {'ratio':>7s}"
            "  (median of repeats)"
        )
        for name, path in (("none", None), ("pft", ckpt)):
            for n, r in ((1, 1), (2, 1), (1, 4), (2, 4)):
                rate = statistics.median(
                    ppo_rate(args.env, path, n, args.steps, r) for _ in range(args.repeats)
                )
                print(f"{name:8s} {n:6d} {r:6d} {rate:9.0f} {rate / ref:7.2f}")


if __name__ == "__main__":
    main()
