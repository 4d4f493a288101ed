"""Env steps per second of every scene, against bare `stepSimulation` of the same scene.

Usage: ``taskset -c 1 python benchmarks/env_speed.py [--steps 3000] [--repeats 3] [--ids ID ...]``

For each id: the median over repeats of env steps/s (policy: wait, except a commit to a random
target at a random step of each episode; resets included, as an agent sees them), and the median
steps/s of ``p.stepSimulation`` on the same PyBullet scene (robot, human capsules, table) measured
in the same run; the ratio env / bare is printed. Both are given by wall clock and by the
process's CPU time: on a shared machine the wall-clock rate also counts time spent waiting for
the core, the CPU-time rate only the work done (the ratio is comparable either way). ``reset %``
is the share of the env's CPU time spent in ``reset`` (sampling the reach and its skeleton).
Pin one core with ``taskset``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import reach_envs


def _clocks() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def env_rate(env: gym.Env, steps: int, seed: int) -> tuple[float, float, float]:
    """(wall steps/s, CPU steps/s, share of CPU time in reset)."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    commit_at, k = int(rng.integers(0, 20)), 0
    reset_cpu = 0.0
    w0, c0 = _clocks()
    for _ in range(steps):
        a = int(rng.integers(1, env.action_space.n)) if k == commit_at else 0
        _, _, te, tr, _ = env.step(a)
        k += 1
        if te or tr:
            r0 = time.process_time()
            env.reset()
            reset_cpu += time.process_time() - r0
            commit_at, k = int(rng.integers(0, 20)), 0
    w1, c1 = _clocks()
    return steps / (w1 - w0), steps / (c1 - c0), reset_cpu / (c1 - c0)


def bare_rate(env: gym.Env, steps: int) -> tuple[float, float]:
    """(wall, CPU) steps/s of `p.stepSimulation` on the env's scene."""
    sim = env.unwrapped.sim
    w0, c0 = _clocks()
    for _ in range(steps):
        sim.step()
    w1, c1 = _clocks()
    return steps / (w1 - w0), steps / (c1 - c0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ids", nargs="*", default=list(reach_envs.ENV_IDS))
    args = ap.parse_args()
    med = statistics.median
    print(
        f"{'env id':26s} {'env/s wall':>10s} {'bare/s wall':>11s} {'ratio':>6s}"
        f" {'env/s cpu':>10s} {'bare/s cpu':>11s} {'ratio':>6s} {'reset %':>8s}"
    )
    for env_id in args.ids:
        env = gym.make(env_id)
        envs = [env_rate(env, args.steps, seed=r) for r in range(args.repeats)]
        bare = [bare_rate(env, args.steps) for _ in range(args.repeats)]
        env.close()
        ew, ec, rs = (med(x[i] for x in envs) for i in range(3))
        bw, bc = (med(x[i] for x in bare) for i in range(2))
        print(
            f"{env_id:26s} {ew:10.0f} {bw:11.0f} {ew / bw:6.2f}"
            f" {ec:10.0f} {bc:11.0f} {ec / bc:6.2f} {100 * rs:8.0f}"
        )


if __name__ == "__main__":
    main()
