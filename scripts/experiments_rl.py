"""RL robot policies: PPO with the PFT belief in its observation against the best threshold rule
(tuned on training seeds) and the oracle, >= 500 test episodes, 95 % bootstrap CIs; or the
multi-agent legibility experiment.

    python scripts/experiments_rl.py --env ReachEnvs/Handover-v0 --max-wall-s 600 --n-envs 1
    python scripts/experiments_rl.py --env ReachEnvs/SortBins-v0 --action-repeat 4 \
        --max-wall-s 1200 --n-envs 1 --tune-episodes 40 --tag _ar4
    python scripts/experiments_rl.py --marl --marl-steps 30000   # legibility (docs/results_rl.md)

Each env run writes ``OUT/<scene>/`` (a `baselines.rl` run folder with ``summary.json`` and
``summary.png``) and prints the summary table; ``--marl`` writes ``OUT/marl_handover.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import torch

#: Per-scene PPO settings. Rewards arrive at the episode's end; SortBins episodes are ~140 steps
#: (120 Hz), so a longer horizon (gamma 0.998) keeps the commit step's credit from vanishing.
HYPERPARAMS: dict[str, dict] = {
    "ReachEnvs/Handover-v0": {"n_steps": 512, "batch_size": 128, "gamma": 0.99},
    "ReachEnvs/SortBins-v0": {"n_steps": 1024, "batch_size": 256, "gamma": 0.998},
}


def run_env(args: argparse.Namespace) -> dict:
    from baselines.rl import evaluate, format_summary, train

    name = args.env.split("/")[-1].split("-")[0].lower() + args.tag
    t0 = time.perf_counter()
    run = train(
        args.env,
        algo="ppo",
        predictor="pft",
        steps=args.steps,
        out=args.out / name,
        n_envs=args.n_envs,
        seed=args.seed,
        # with an action repeat the episode has Handover's ~35 decisions: Handover's settings
        hyperparams=HYPERPARAMS["ReachEnvs/Handover-v0"]
        if args.action_repeat > 1
        else HYPERPARAMS.get(args.env),
        eval_freq=50_000,
        eval_episodes=20,
        checkpoint_freq=200_000,
        max_wall_s=args.max_wall_s,
        action_repeat=args.action_repeat,
        actions=args.actions,
        progress_bar=False,
    )
    cfg = json.loads((run / "config.json").read_text())
    print(
        f"trained {cfg['trained_steps']} steps in {cfg['train_wall_s']:.0f} s "
        f"({cfg['train_steps_per_s']:.0f} steps/s, {args.n_envs} envs)",
        flush=True,
    )
    summary = evaluate(run, episodes=args.episodes, seed=0, tune_episodes=args.tune_episodes)
    print(format_summary(summary))
    print(f"total wall {time.perf_counter() - t0:.0f} s; wrote {run / 'summary.json'}")
    return summary


def run_marl(args: argparse.Namespace) -> dict:
    import reach_envs
    from baselines import make
    from baselines.rl.marl import legibility_experiment
    from baselines.wrappers import RobotBelief
    from human_models.fileio import atomic_write

    def scene(human: str) -> Any:
        par = reach_envs.parallel_env(scene="handover", human=human)
        if args.marl_predictor == "none":
            return par
        # a predictor that needs no training data, so it favours neither kind of human
        return RobotBelief(par, make(args.marl_predictor))

    t0 = time.perf_counter()
    rep = legibility_experiment(
        scene,
        rounds=args.marl_rounds,
        steps_per_round=args.marl_steps,
        episodes=args.marl_episodes,
        seed=args.seed,
        hyperparams=None if args.marl_predictor == "none" else {"ent_coef": 0.0},
    )
    rep["robot_predictor"] = args.marl_predictor
    rep["wall_s"] = time.perf_counter() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "marl_handover.json"
    atomic_write(path, json.dumps(rep, indent=2))
    for cond in ("robot_vs_scripted", "robot_vs_learned_human"):
        m = rep[cond]
        print(
            f"{cond:24s} accuracy {m['accuracy']['mean']:.3f}  decision "
            f"{m['decision_time_s']['mean']:.3f} s [{m['decision_time_s']['lo']:.3f}, "
            f"{m['decision_time_s']['hi']:.3f}]  fraction {m['decision_fraction']['mean']:.3f}  "
            f"reward {m['reward']['mean']:.3f}"
        )
    print(f"wall {rep['wall_s']:.0f} s; wrote {path}")
    return rep


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="ReachEnvs/Handover-v0")
    p.add_argument("--out", type=Path, default=Path("runs/experiments_rl"))
    p.add_argument("--steps", type=int, default=5_000_000, help="step cap (wall cap usually hits)")
    p.add_argument("--max-wall-s", type=float, default=1080.0, help="training wall-time cap")
    p.add_argument("--n-envs", type=int, default=2)
    p.add_argument("--action-repeat", type=int, default=1, help="env steps per decision")
    p.add_argument("--tag", default="", help="suffix of the run folder name")
    p.add_argument(
        "--actions",
        default="top",
        choices=("targets", "top"),
        help="top: wait / commit to the belief's top target (BeliefRankActions)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--tune-episodes", type=int, default=100)
    p.add_argument("--marl", action="store_true", help="run the legibility experiment instead")
    p.add_argument("--marl-rounds", type=int, default=3)
    p.add_argument("--marl-steps", type=int, default=20_000)
    p.add_argument("--marl-episodes", type=int, default=200)
    p.add_argument(
        "--marl-predictor",
        default="nearest_direction",
        help="the robot's belief (RobotBelief; 'none': raw observations, Discrete(K+1))",
    )
    args = p.parse_args()
    torch.set_num_threads(1)
    if args.marl:
        run_marl(args)
    else:
        run_env(args)


if __name__ == "__main__":
    main()
