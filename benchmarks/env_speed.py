"""Env steps per second of every scene; with ``--compare`` side by side with another checkout.

Usage::

    taskset -c 1 python benchmarks/env_speed.py [--steps 3000] [--repeats 3] [--ids ID ...]
    taskset -c 1 python benchmarks/env_speed.py --compare /tmp/env_old [--repeats 5]
    taskset -c 1 python benchmarks/env_speed.py --panda [--ids ReachEnvs/Handover-v0]

For each id: the median over repeats of env steps/s (policy: wait, except a commit to a random
target at a random step of each episode; resets included, as an agent sees them), by wall clock
and by the process's CPU time (on a shared machine the wall-clock rate also counts time spent
waiting for the core, the CPU-time rate only the work done), and ``reset %``, the share of the
CPU time spent in ``reset`` (sampling the reach and its skeleton).

Beside it, ``bare/s``: the CPU rate of only the PyBullet calls a step needs, in the same
process, on the env's own world and reaches — the arm's joints written (one call), the person's
bodies that moved placed, and one closest-points query between the arm and the reaching hand —
and ``env/bare``, the env's CPU rate without its resets over that rate.

``--panda`` times panda-gym's ``PandaReach-v3`` (the ``bench`` extra; random actions, resets
included) in the same process, alternating with each id, and prints each id's rate over it.

``--compare ROOT`` times the env of another checkout of the project (e.g. a ``git worktree`` of an
older commit) against this one: each repeat runs one subprocess per checkout (``PYTHONPATH`` set
to its root) at the same time, with the same seed, so that on one pinned core both share the
same load; it prints the median and the best CPU steps/s of both and the ratios this / other.
Pin one core with ``taskset`` (both processes then share it).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def env_rate(env: gym.Env, steps: int, seed: int) -> tuple[float, float, float]:
    """(wall steps/s, CPU steps/s, share of CPU time in reset)."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    commit_at, k = int(rng.integers(0, 20)), 0
    reset_cpu = 0.0
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        a = int(rng.integers(1, env.action_space.n)) if k == commit_at else 0
        _, _, te, tr, _ = env.step(a)
        k += 1
        if te or tr:
            r0 = time.process_time()
            env.reset()
            reset_cpu += time.process_time() - r0
            commit_at, k = int(rng.integers(0, 20)), 0
    w1, c1 = time.perf_counter(), time.process_time()
    return steps / (w1 - w0), steps / (c1 - c0), reset_cpu / (c1 - c0)


def bare_rate(env: gym.Env, steps: int, seed: int) -> float:
    """CPU steps/s of only the PyBullet calls a step of `env` needs (module docstring), replaying
    the frames of the reaches `env` samples from `seed` (the bodies' precomputed poses)."""
    import pybullet as p

    from reach_envs.robot import ARM_JOINTS

    u = env.unwrapped
    cid, robot = u.sim.client_id, u.robot.uid
    joints = list(ARM_JOINTS)
    q = [[float(v)] for v in u.goals.ready_q]
    zeros = [[0.0] for _ in joints]
    reset, place = p.resetJointStatesMultiDof, p.resetBasePositionAndOrientation
    closest = p.getClosestPoints
    cpu, done = 0.0, 0
    env.reset(seed=seed)
    while done < steps:
        caps = u.human.capsules  # this reach's poses, computed at reset (not timed)
        uids, poses, changed = caps._uids, caps._poses, caps._changed
        hand = caps.reaching_uids[0]
        n = min(len(poses), steps - done)
        c0 = time.process_time()
        for f in range(n):
            reset(robot, joints, q, zeros, physicsClientId=cid)
            moved = changed[f] or [True] * len(uids)
            for uid, (pos, orn), m in zip(uids, poses[f], moved, strict=False):
                if m:
                    place(uid, pos, orn, physicsClientId=cid)
            closest(robot, hand, u._query_m, physicsClientId=cid)
        cpu += time.process_time() - c0
        done += n
        env.reset()
    return done / cpu


def panda_rate(steps: int, seed: int) -> float:
    """CPU steps/s of panda-gym's PandaReach-v3 under random actions, resets included."""
    import panda_gym  # noqa: F401 - registers the Panda ids

    from reach_envs.sim import quiet_output

    with quiet_output():  # its PyBullet client prints its options
        env = gym.make("PandaReach-v3")
    env.action_space.seed(seed)
    env.reset(seed=seed)
    c0 = time.process_time()
    for _ in range(steps):
        _, _, te, tr, _ = env.step(env.action_space.sample())
        if te or tr:
            env.reset()
    rate = steps / (time.process_time() - c0)
    env.close()
    return rate


def against_panda(ids: list[str], steps: int, repeats: int) -> None:
    """Median CPU steps/s of each id and of PandaReach-v3, alternating, and their ratio."""
    med = statistics.median
    print(f"{'env id':26s} {'env cpu/s':>10s} {'PandaReach':>10s} {'env/panda':>9s}")
    for env_id in ids:
        ours, panda = [], []
        for r in range(repeats):
            env = gym.make(env_id)
            ours.append(env_rate(env, steps, seed=r)[1])
            env.close()
            panda.append(panda_rate(steps, seed=r))
        print(f"{env_id:26s} {med(ours):10.0f} {med(panda):10.0f} {med(ours) / med(panda):9.2f}")


def _worker(env_id: str, steps: int, seed: int) -> None:
    """One timing in this process (the checkout on ``PYTHONPATH``), printed as JSON."""
    import reach_envs  # noqa: F401 - registers the ids

    env = gym.make(env_id)
    wall, cpu, reset = env_rate(env, steps, seed)
    env.close()
    print(json.dumps({"wall": wall, "cpu": cpu, "reset": reset}))


def _start(root: Path, env_id: str, steps: int, seed: int) -> subprocess.Popen:
    """`_worker` in a subprocess that imports the project from `root`."""
    script = str(Path(__file__).resolve())
    cmd = [sys.executable, script, "--worker", "--ids", env_id, "--steps", str(steps)]
    cmd += ["--seed", str(seed)]
    env = {**os.environ, "PYTHONPATH": str(root)}
    pipe = subprocess.PIPE
    return subprocess.Popen(cmd, env=env, stdout=pipe, stderr=pipe, text=True, cwd=root)


def _result(proc: subprocess.Popen) -> dict[str, float]:
    out, err = proc.communicate()
    if proc.returncode:
        raise RuntimeError(f"benchmark worker {proc.args} failed ({proc.returncode}):\n{err}")
    return json.loads(out.strip().splitlines()[-1])


def compare(other: Path, ids: list[str], steps: int, repeats: int) -> None:
    """Median and best CPU steps/s of this checkout and of `other`, per id; each repeat runs
    both at the same time (on the cores this process may use), so that both see the same load."""
    med = statistics.median
    print(
        f"{'env id':26s} {'this cpu/s':>10s} {'other cpu/s':>11s} {'this/other':>10s}"
        f" {'best this':>10s} {'best other':>11s} {'this/other':>10s}"
    )
    for env_id in ids:
        runs: dict[str, list[float]] = {"this": [], "other": []}
        for r in range(repeats):
            procs = {
                name: _start(root, env_id, steps, r)
                for name, root in (("this", ROOT), ("other", other))
            }
            for name, proc in procs.items():
                runs[name].append(_result(proc)["cpu"])
        new, old = med(runs["this"]), med(runs["other"])
        best_new, best_old = max(runs["this"]), max(runs["other"])
        print(
            f"{env_id:26s} {new:10.0f} {old:11.0f} {new / old:10.3f}"
            f" {best_new:10.0f} {best_old:11.0f} {best_new / best_old:10.3f}"
        )


def main() -> None:
    import reach_envs

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ids", nargs="*", default=list(reach_envs.ENV_IDS))
    ap.add_argument("--compare", type=Path, help="root of another checkout to time against")
    ap.add_argument("--panda", action="store_true", help="time PandaReach-v3 beside each id")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        _worker(args.ids[0], args.steps, args.seed)
        return
    if args.panda:
        against_panda(args.ids, args.steps, args.repeats)
        return
    if args.compare is not None:
        compare(args.compare.resolve(), args.ids, args.steps, args.repeats)
        return
    med = statistics.median
    print(
        f"{'env id':26s} {'env/s wall':>10s} {'env/s cpu':>10s} {'reset %':>8s}"
        f" {'bare/s':>8s} {'env/bare':>8s}"
    )
    for env_id in args.ids:
        env = gym.make(env_id)
        rates = [env_rate(env, args.steps, seed=r) for r in range(args.repeats)]
        bare = med(bare_rate(env, args.steps, seed=r) for r in range(args.repeats))
        env.close()
        wall, cpu, reset = (med(x[i] for x in rates) for i in range(3))
        steps_only = med(x[1] / (1.0 - x[2]) for x in rates)  # CPU rate without the resets
        print(
            f"{env_id:26s} {wall:10.0f} {cpu:10.0f} {100 * reset:8.0f}"
            f" {bare:8.0f} {steps_only / bare:8.3f}"
        )


if __name__ == "__main__":
    main()
