"""Env steps per second of every scene, against bare `stepSimulation` of the same scene.

Usage: ``python benchmarks/env_speed.py [--steps 3000] [--repeats 3] [--ids ReachEnvs/Handover-v0]``

For each id: the median over repeats of env steps/s (policy: wait, except a commit to a random
target at a random step of each episode; resets included), and the median steps/s of
``p.stepSimulation`` on the same PyBullet scene (robot, human capsules, table) measured in the
same run; the ratio env / bare is printed. One core: run with ``taskset -c 0`` to pin it.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import reach_envs


def env_rate(env: gym.Env, steps: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    commit_at, k = int(rng.integers(0, 20)), 0
    t0 = time.perf_counter()
    for _ in range(steps):
        a = int(rng.integers(1, env.action_space.n)) if k == commit_at else 0
        _, _, te, tr, _ = env.step(a)
        k += 1
        if te or tr:
            env.reset()
            commit_at, k = int(rng.integers(0, 20)), 0
    return steps / (time.perf_counter() - t0)


def bare_rate(env: gym.Env, steps: int) -> float:
    sim = env.unwrapped.sim
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step()
    return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ids", nargs="*", default=list(reach_envs.ENV_IDS))
    args = ap.parse_args()
    print(f"{'env id':26s} {'env steps/s':>12s} {'bare stepSim/s':>15s} {'ratio':>7s}")
    for env_id in args.ids:
        env = gym.make(env_id)
        env_rates = [env_rate(env, args.steps, seed=r) for r in range(args.repeats)]
        bare = [bare_rate(env, args.steps) for _ in range(args.repeats)]
        env.close()
        e, b = statistics.median(env_rates), statistics.median(bare)
        print(f"{env_id:26s} {e:12.0f} {b:15.0f} {e / b:7.2f}")


if __name__ == "__main__":
    main()
