"""The parent's side of a policy submission: a trained RL run scored on a task's paired episodes.

`run_policy_task` runs the task's online part only: per seed, the same paired test episodes as the
predictors' (`leaderboard.protocol.online.paired_episodes`: same reaches, env seeds, sensor noise
and reference returns), with the run's policy committing. The parent owns the env; the run (its
predictor and its SB3 policy: a run folder is code) acts in a jailed child with the task's limits
(`SandboxedPolicy`, child side `leaderboard.trust.child_policy`): per env step the parent sends the
base observation and the public part of the info, the child replies with the raw env action, which
the parent checks against the env's action space. A task of another scene or sensor than the run's
(or whose env the run's env kwargs change), or without an online part, is not applicable
(`NotApplicableTask`); a broken run, an invalid action, a crash or a limit gives a `FailedTask`
whose fix speaks of run folders.
"""

from __future__ import annotations

import time
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from leaderboard.execution.entries import Entry
from leaderboard.protocol.data import TaskData
from leaderboard.protocol.suites import Task
from leaderboard.protocol.task_results import (
    FailedTask,
    NotApplicableTask,
    PolicyTaskResult,
    TaskOutcome,
)
from leaderboard.trust.child_policy import public_info
from leaderboard.trust.failures import SubmissionFailure
from leaderboard.trust.jail import Jail
from leaderboard.trust.sandbox import FactorySpec, Limits, SandboxedPredictor
from leaderboard.trust.seal import Seal

#: largest reply of the child to a policy call (bytes): ``{"action": a}``
ACTION_REPLY_CAP = 4096

#: env kwargs of a run that leave the task's env as it is (the observation's format, the sensor,
#: and what only shapes training: rewards, the conflict margin, the env's own pool of people)
SAME_ENV_KWARGS = frozenset(
    {"flatten", "sensor", "reward_weights", "safety_margin_m", "n_subjects"}
)

#: what to change, per failure cause, for a run folder
POLICY_FIXES: dict[str, str] = {
    "factory": "the run folder must load with `reach-envs evaluate RUN_DIR` (weights that fit the "
    "model rebuilt from config.json, the predictor checkpoint of the same scene); retrain it",
    "import": "the run folder must load with `reach-envs evaluate RUN_DIR`; retrain it",
    "update": "the run's policy or predictor raised while acting; check that `reach-envs "
    "evaluate RUN_DIR` runs, and retrain with this version of reach-envs",
    "protocol": "the policy must return one action of the env's Discrete(K + 1) space per step "
    "(0 waits, k commits to target k - 1)",
    "timeout": "the task's time budget covers all of its episodes; use a smaller policy or "
    "predictor, or a larger action repeat",
    "memory": "the run's predictor and policy must fit the task's memory limit",
}


class SandboxedPolicy(SandboxedPredictor):
    """A run folder's policy in a jailed child process (`leaderboard.trust.child_policy`).

    Args:
        run_dir: the run folder (absolute).
        limits: the task's wall-clock and memory limits.
    """

    def __init__(self, run_dir: Path, limits: Limits) -> None:
        super().__init__(FactorySpec(f"{run_dir}:policy"), limits)
        self.run_dir = Path(run_dir)
        self.n_steps = 0
        self.seed = -1  # the task seed being scored

    def start(self) -> SandboxedPolicy:
        """Start the jailed child (the run folder readable in it) and load the run there."""
        from human_models.fileio import BoundedReadError, check_folder
        from leaderboard.trust.sandbox import MAX_FOLDER_BYTES, MAX_FOLDER_FILES

        fix = "move checkpoints/ and tb/ out of the run folder (scoring reads none of them)"
        try:  # the child sees a snapshot of the run folder: bounded before it is made
            check_folder(self.run_dir, MAX_FOLDER_BYTES, MAX_FOLDER_FILES, fix)
        except (BoundedReadError, OSError) as exc:
            raise SubmissionFailure("factory", f"{self.run_dir}: {exc}") from None
        self._deadline = time.monotonic() + self.limits.wall_s
        self._jail = Jail(self.limits.memory_mb)
        self._conn = Connection(self._jail.start((str(self.run_dir),)).detach())
        self._jail.arm(self._deadline)
        hello = self._recv("start").value
        facts = hello.get("isolation") if isinstance(hello, dict) else None
        self.isolation = self._jail.isolation(facts if isinstance(facts, dict) else {})
        self._call("policy_load", str(self.run_dir), phase="load", cap=ACTION_REPLY_CAP)
        return self

    def act(self, op: str, obs: Any, info: dict[str, Any], n_actions: int) -> int:
        """The child's raw env action for `obs` (``op``: ``policy_reset`` at an episode's first
        observation, else ``policy_step``), checked to be in ``0 .. n_actions - 1``."""
        sent = {k: np.asarray(v) for k, v in obs.items()}
        msg = self._call(op, sent, public_info(info), cap=ACTION_REPLY_CAP)
        value = msg.value if isinstance(msg.value, dict) else {}
        a = value.get("action")
        if not (isinstance(a, int) and not isinstance(a, bool) and 0 <= a < n_actions):
            raise self._fail(
                "protocol",
                f"{self.run_dir}: the policy's action {a!r} is not in Discrete({n_actions})",
            )
        self.n_steps += 1
        return a


class RemotePolicy:
    """The commit policy of `leaderboard.protocol.online` for a `SandboxedPolicy` (``reset(info)``
    then
    one ``(obs, info) -> action`` per env step)."""

    def __init__(self, sb: SandboxedPolicy, n_actions: int) -> None:
        self.sb, self.n_actions = sb, int(n_actions)
        self._first = True

    def reset(self, info: dict[str, Any]) -> None:
        self._first = True

    def __call__(self, obs: Any, info: dict[str, Any]) -> int:
        op = "policy_reset" if self._first else "policy_step"
        self._first = False
        return self.sb.act(op, obs, info, self.n_actions)


def _not_applicable(task: Task, info: dict[str, Any], online: bool) -> str | None:
    """Why the run does not apply to `task` (None: it does)."""
    if not online:
        return "the online part was switched off (policies are scored online only)"
    if task.data is not None or task.online.n_episodes <= 0:
        return "the task has no online part (recorded data or no episodes)"
    if info["layout"] != task.layout:
        return (
            f"the run was trained on {info['env_id']} (layout {info['layout']!r}); this task's "
            f"layout is {task.layout!r}"
        )
    if info["sensor"] != task.sensor:
        return f"the run was trained with sensor {info['sensor']!r}; this task's is {task.sensor!r}"
    other = sorted(set(info["env_kwargs"]) - SAME_ENV_KWARGS)
    if other:
        return f"the run's env differs from the task's env in {other} ({info['env_kwargs']})"
    return None


def _policy_failure(f: SubmissionFailure) -> SubmissionFailure:
    """`f` with the fix for a run folder (the predictors' fixes speak of predictors)."""
    return SubmissionFailure(f.cause, f.detail, POLICY_FIXES.get(f.cause, f.fix))


def _episodes(
    sb: SandboxedPolicy, task: Task, data: dict[int, TaskData], seal: Seal | None, phases: dict
) -> list[Any]:
    """Every seed's paired test episodes under the sandboxed policy (`data` per task seed)."""
    from human_models.layouts import get_layout
    from leaderboard.protocol.online import paired_episodes

    remote = RemotePolicy(sb, get_layout(task.layout).n_targets + 1)
    out = []
    for seed in task.seeds:
        t0, sb.seed = time.monotonic(), seed
        out += paired_episodes(task, data[seed], seed, seal, lambda i: remote)
        phases["online"] += time.monotonic() - t0
    return out


def run_policy_task(
    entry: Entry, task: Task, *, online: bool = True, seal: Seal | None = None
) -> TaskOutcome:
    """Score the run folder of policy `entry` on `task`: a `PolicyTaskResult`, a
    `NotApplicableTask` or a `FailedTask` (the time budget covers every seed's episodes)."""
    from leaderboard.execution.policy_entry import policy_label, run_dir_of, run_info
    from leaderboard.protocol.commit_score import OnlineResult
    from leaderboard.protocol.data import prepare_task
    from leaderboard.protocol.online import references

    t_start = time.monotonic()
    run_dir = run_dir_of(entry)
    try:
        info = run_info(run_dir)
    except (OSError, ValueError) as exc:  # RunFolderError is a ValueError
        f = SubmissionFailure("factory", f"{run_dir}: {exc}", POLICY_FIXES["factory"])
        return FailedTask(task.name, task.layout, -1, f, {}, time.monotonic() - t_start)
    why = _not_applicable(task, info, online)
    if why is not None:
        return NotApplicableTask(task.name, task.layout, why, {"run": info})
    phases = {"prepare": 0.0, "start": 0.0, "online": 0.0}
    data = {seed: prepare_task(task, seed, seal) for seed in task.seeds}
    for seed in task.seeds:  # reference returns before the policy's clock starts
        references(task, data[seed], seed, seal)
    phases["prepare"] = time.monotonic() - t_start
    sb = SandboxedPolicy(run_dir, Limits(task.time_budget_s, task.memory_mb))
    pinfo: dict[str, Any] = {"run": info}
    try:
        t0 = time.monotonic()
        sb.start()
        pinfo["isolation"] = dict(sb.isolation)
        phases["start"] = time.monotonic() - t0
        episodes = _episodes(sb, task, data, seal, phases)
    except Exception as exc:
        f = (
            _policy_failure(exc)
            if isinstance(exc, SubmissionFailure)
            else SubmissionFailure("crash", f"harness error: {exc!r}")
        )
        return FailedTask(task.name, task.layout, sb.seed, f, pinfo, time.monotonic() - t_start)
    finally:
        sb.close()
    pinfo["n_steps"] = sb.n_steps
    return PolicyTaskResult(
        task.name,
        task.layout,
        data[task.seeds[0]].test.layout.n_targets,
        tuple(task.seeds),
        pinfo,
        time.monotonic() - t_start,
        phases,
        OnlineResult.of(episodes, policy_label(info)),
    )
