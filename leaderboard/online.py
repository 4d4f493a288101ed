"""The online part of a task: the predictor in the task's env, replaying test reaches.

Each episode replays one test reach (the true motion drives the physics, the sensor's
observation feeds the predictor) under `baselines.wrappers.ThresholdCommit` at each of the
task's thresholds; the env reports the decision time, whether the commit was correct, conflicts,
the reward and the tolerance index (TI). `OnlineResult` (in `leaderboard.results`) pools them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from human_models.data import ReachDataset
from leaderboard.data import TaskData
from leaderboard.results import Episode
from leaderboard.sandbox import SandboxedPredictor
from leaderboard.suites import Task

#: the commit policy of the online episodes (recorded in the result)
POLICY = "baselines.wrappers.ThresholdCommit"
#: episode e of seed s resets the env with seed ``s * ENV_SEED_STRIDE + e``
ENV_SEED_STRIDE = 100_003


class ReplayOrLive:
    """The predictor the online commit policy talks to.

    The bins and assembly scenes are open loop (the person's motion does not depend on the
    robot), so an episode replaying test reach i streams exactly the frames that the offline pass
    streamed: their recorded beliefs are served without calling the predictor again. The moment a
    frame differs (a handover re-targets the hand to the waiting gripper) the live sandboxed
    predictor is reset, fed the frames seen so far, and answers from then on.
    """

    def __init__(self, sb: SandboxedPredictor, traces: list[np.ndarray], test: ReachDataset):
        from baselines.base import frames_of

        self.sb = sb
        self.traces = traces
        self.frames = [frames_of(tr) for tr in test]
        self._i = 0
        self._label: int | None = None

    @property
    def uses_label(self) -> bool:
        return self.sb.uses_label

    def expect(self, i: int, label: int | None) -> None:
        """The next episode replays test reach `i` (`label`: its target, for the oracle)."""
        self._i, self._label = int(i), label

    def reset(
        self, layout: Any, *, start: int | None = None, prior: np.ndarray | None = None
    ) -> None:
        self.layout = layout
        self._args = (layout, start, prior)
        self._hist: list[Any] = []
        self._live = False

    def _go_live(self) -> None:
        layout, start, prior = self._args
        self.sb.prefetch(None)
        self.sb.reset(layout, start=start, prior=prior)
        if self.sb.uses_label and self._label is not None:
            self.sb.set_label(self._label)
        for f in self._hist:
            self.sb.update(f)
        self._live = True

    def update(self, frame: Any) -> Any:
        from baselines.base import Belief

        j = len(self._hist)
        ref = self.frames[self._i]
        if (
            not self._live
            and j < len(ref)
            and abs(ref[j].t - float(frame.t)) < 1e-9
            and np.array_equal(ref[j].hand, np.asarray(frame.hand, float), equal_nan=True)
        ):
            self._hist.append(frame)
            return Belief(self.traces[self._i][j])
        if not self._live:
            self._go_live()
        self._hist.append(frame)
        return self.sb.update(frame)


def _episode(env: Any, policy: Any, data: TaskData, i: int, env_seed: int) -> dict[str, Any]:
    """Run one episode on test reach `i`; the env's final info plus ``reward`` (the return)."""
    obs, info = env.reset(
        seed=env_seed, options={"trajectory": data.test_truth[i], "observed": data.test[i]}
    )
    info = dict(info)
    info["task_prior"] = None if data.priors is None else data.priors[i]
    policy.reset(info)
    total, done = 0.0, False
    while not done:
        obs, r, term, trunc, info = env.step(int(policy(obs, info)))
        total += float(r)
        done = bool(term or trunc)
    return {**info, "reward": total}


def _record(info: dict[str, Any], threshold: float, reach: int, seed: int) -> Episode:
    dt_s = float(info.get("decision_time_s", -1.0))
    dfrac = float(info.get("decision_fraction", -1.0))
    committed = math.isfinite(dt_s) and dt_s >= 0  # the env reports -1: no commit
    return Episode(
        threshold=threshold,
        reach=reach,
        seed=seed,
        correct=float(bool(info.get("correct", False))),
        conflict=float(bool(info.get("conflict", False))),
        committed=float(committed),
        decision_time_s=dt_s if committed else math.nan,
        decision_fraction=dfrac if committed else math.nan,
        reward=info["reward"],
        ti=float(info.get("ti", math.nan)),
    )


def run_episodes(
    sb: SandboxedPredictor, task: Task, data: TaskData, seed: int, traces: list[np.ndarray]
) -> list[Episode]:
    """The online episodes of one seed: ``task.online.n_episodes`` test reaches (evenly spaced)
    at each threshold, the policy being `POLICY` on `ReplayOrLive`."""
    import gymnasium as gym

    import reach_envs  # noqa: F401 - registers the ids
    from baselines.wrappers import ThresholdCommit
    from human_models.layouts import get_layout

    on = task.online
    n = len(data.test)
    picks = np.linspace(0, n - 1, min(on.n_episodes, n)).round().astype(int)
    episodes: list[Episode] = []
    pred = ReplayOrLive(sb, traces, data.test)
    env = gym.make(get_layout(task.layout).env_id, sensor=task.sensor)
    try:
        for thr in on.thresholds:
            policy = ThresholdCommit(pred, threshold=thr, min_fraction=on.min_fraction)
            for e, i in enumerate(picks):
                pred.expect(i, int(data.test[i].target) if sb.uses_label else None)
                info = _episode(env, policy, data, int(i), seed * ENV_SEED_STRIDE + e)
                episodes.append(_record(info, thr, int(i), seed))
    finally:
        env.close()
    return episodes
