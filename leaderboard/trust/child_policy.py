"""The sandbox child's side of a policy submission: a trained RL run acting in the parent's env.

The parent (`leaderboard.execution.policy_sandbox`) owns the real env. Here the run's env stack
(`baselines.rl.runs.rebuild_env`: action repeat, the run's predictor in the observation, belief
ranked actions...) is rebuilt and its base env is replaced by a `ProxyEnv` whose ``reset`` and
``step`` return what the parent sends. The run's policy (weights only, `baselines.rl.runs.
load_policy`; SB3's argmax action) loops over that stack in a thread; the proxy's ``step`` hands
the raw env action to the main thread and blocks until the parent sends the step's result. So
the run's wrappers behave exactly as in training, and what they see is what the parent sends:
the base observation, and of the env's info only `PUBLIC_INFO` (never the true target, the
correctness or the rewards, which the wrappers never act on).

Calls (`POLICY_HANDLERS`, dispatched by `leaderboard.trust.child`): ``policy_load(run_dir)``,
``policy_reset(obs, info)`` and ``policy_step(obs, info)``; the latter two reply with
``{"action": a}``, the raw env action for the observation just sent.
"""

from __future__ import annotations

import queue
import threading
import traceback
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from leaderboard.trust import wire

if TYPE_CHECKING:
    import gymnasium as gym

#: the env info keys a policy's wrappers receive (at reset and every step): the sensor frames,
#: the robot's own commitment, the layout, the reach's start and the task prior
PUBLIC_INFO: tuple[str, ...] = (
    "sensor_frames",
    "commitment",
    "layout",
    "start",
    "task_prior",
    "n_targets",
    "sensor",
    "dt_s",
)

_END = object()  # the parent moved on: the proxy's episode is over


def public_info(info: dict[str, Any]) -> dict[str, Any]:
    """The `PUBLIC_INFO` entries of an env `info` (what the parent sends)."""
    return {k: info[k] for k in PUBLIC_INFO if k in info}


class ProxyEnv:
    """The base env of a run's stack, fed by the parent: `reset` and `step` hand over the
    request (`outbox`) and return the parent's answer (`inbox`).

    Args:
        base: the run's real base env (``gym.make(env_id, **env_kwargs)``); only its spaces,
            layout and observation format are kept.
    """

    def __init__(self, base: Any) -> None:
        import gymnasium as gym

        self.observation_space = base.observation_space
        self.action_space = base.action_space
        self.layout = base.unwrapped.layout
        self.spec = base.spec
        self.metadata: dict[str, Any] = dict(getattr(base, "metadata", {}) or {})
        self.render_mode = None
        self.np_random = np.random.default_rng(0)
        self._dict_space = base.unwrapped.dict_observation_space
        self._flatten = isinstance(self.observation_space, gym.spaces.Box)
        self.inbox: queue.Queue[Any] = queue.Queue()
        self.outbox: queue.Queue[tuple[Any, ...]] = queue.Queue()
        self._last: Any = None
        self._commitment = -1

    @property
    def unwrapped(self) -> ProxyEnv:
        return self

    def _obs(self, obs: dict[str, Any]) -> Any:
        """The parent's ``Dict`` observation in the run's format (flattened like the env's
        ``flatten=True``: `spaces.flatten` of the same ``Dict`` space)."""
        from gymnasium import spaces

        if set(obs) != set(self._dict_space.spaces):
            raise ValueError(
                f"observation keys {sorted(obs)} differ from the run's env "
                f"{sorted(self._dict_space.spaces)}"
            )
        out = spaces.flatten(self._dict_space, obs) if self._flatten else obs
        self._last = out
        return out

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[Any, dict]:
        self.outbox.put(("reset",))
        obs, info = self.inbox.get()
        self._commitment = int(info.get("commitment", -1))
        return self._obs(obs), info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        a = int(np.asarray(action).item())
        if not self.action_space.contains(a):
            raise ValueError(f"the stack produced the env action {a}, not in {self.action_space}")
        self.outbox.put(("action", a))
        item = self.inbox.get()
        if item is _END:  # the parent's episode ended after this action: nothing more to see
            return self._last, 0.0, False, True, {"commitment": self._commitment}
        obs, info = item
        self._commitment = int(info.get("commitment", self._commitment))
        return self._obs(obs), 0.0, False, False, info

    def close(self) -> None:
        pass


#: the wrapper classes `baselines.rl.stack.make_env_stack` puts around the base env
def _stack_wrappers() -> tuple[type[gym.Wrapper[Any, Any, Any, Any]], ...]:
    import gymnasium as gym

    from baselines.wrappers import ActionRepeat, BeliefRankActions, PredictorObservation

    return ActionRepeat, PredictorObservation, BeliefRankActions, gym.wrappers.FlattenObservation


def proxy_stack(run_dir: str, cfg: dict[str, Any]) -> tuple[Any, ProxyEnv]:
    """The run's env stack (rebuilt and checked against its record) with its base env replaced
    by a `ProxyEnv`: (the stack, the proxy)."""
    from baselines.rl.runs import rebuild_env

    env = rebuild_env(run_dir)
    kinds = _stack_wrappers()
    outer: gym.Wrapper[Any, Any, Any, Any] | None = None
    node = env
    while isinstance(node, kinds):
        outer, node = node, node.env
    proxy = ProxyEnv(node)
    node.close()  # the real base env: only its spaces were needed
    if outer is None:
        return proxy, proxy
    # the proxy stands in for the base env (spaces, reset, step, close, unwrapped) without
    # subclassing gym.Env, so that importing this module does not import gymnasium
    outer.env = cast("gym.Env[Any, Any]", proxy)
    return env, proxy


class PolicyRunner:
    """The run's policy acting on its proxied stack, in a daemon thread."""

    def __init__(self, run_dir: str) -> None:
        from baselines.rl.runs import load_policy, read_run_config

        cfg = read_run_config(run_dir)
        self.model = load_policy(run_dir, cfg)
        own = self.model.get_env()
        if own is not None:
            own.close()
        self.stack, self.proxy = proxy_stack(run_dir, cfg)
        self.in_step = False
        threading.Thread(target=self._loop, daemon=True, name="policy").start()

    def _loop(self) -> None:
        try:
            while True:
                obs, _ = self.stack.reset()
                done = False
                while not done:
                    action, _ = self.model.predict(obs, deterministic=True)
                    obs, _, term, trunc, _ = self.stack.step(action)
                    done = bool(term or trunc)
        except BaseException as exc:
            self.proxy.outbox.put(("error", f"{exc!r}\n{traceback.format_exc(limit=-4)}"))

    def _next_action(self) -> bytes:
        item = self.proxy.outbox.get()
        if item[0] == "action":
            self.in_step = True
            return wire.encode("ok", {"action": int(item[1])})
        self.in_step = False
        if item[0] == "error":
            return wire.encode_error("update", f"the policy raised {item[1]}")
        return wire.encode_error("protocol", f"the policy's stack asked for {item[0]!r}")

    def reset(self, obs: dict[str, Any], info: dict[str, Any]) -> bytes:
        if self.in_step:
            self.proxy.inbox.put(_END)
        item = self.proxy.outbox.get()  # the stack's reset of the next episode
        if item[0] != "reset":
            self.in_step = False
            return wire.encode_error("update", f"ending the last episode: {item[1]}")
        self.proxy.inbox.put((obs, info))
        return self._next_action()

    def step(self, obs: dict[str, Any], info: dict[str, Any]) -> bytes:
        if not self.in_step:
            return wire.encode_error("protocol", "policy_step() before policy_reset()")
        self.proxy.inbox.put((obs, info))
        return self._next_action()


def _load(server: Any, run_dir: str) -> bytes:
    """Load the run folder's policy (weights only) and start its thread."""
    try:
        import torch

        torch.set_num_threads(1)
        server.pred = PolicyRunner(str(run_dir))
    except MemoryError:
        raise
    except Exception as exc:
        return wire.encode_error("factory", f"loading the run folder {run_dir} failed: {exc!r}")
    return wire.encode("ok", {"loaded": True})


def _runner(server: Any) -> PolicyRunner:
    if not isinstance(server.pred, PolicyRunner):
        raise RuntimeError("policy_load() was not called")
    return server.pred


def _reset(server: Any, obs: dict[str, Any], info: dict[str, Any]) -> bytes:
    return _runner(server).reset(obs, public_info(info))


def _step(server: Any, obs: dict[str, Any], info: dict[str, Any]) -> bytes:
    return _runner(server).step(obs, public_info(info))


POLICY_HANDLERS: dict[str, Callable[..., bytes]] = {
    "policy_load": _load,
    "policy_reset": _reset,
    "policy_step": _step,
}
