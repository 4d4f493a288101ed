"""One executor interface, three engines: in this process, a local process pool, Ray.

A `Job` is a picklable top-level function with its arguments and the resources it needs; an
engine runs jobs and yields ``(job, result)`` pairs as they finish, in any order (a job that
raised, or whose worker died, yields the exception as its result). ``cancel(keys)`` drops jobs
that have not started (a started job runs to its end). Every engine calls its ``setup``
function once in each worker process before the worker's first job.

- `SerialExecutor`: in this process, in order (no worker: ``setup`` is not called).
- `PoolExecutor`: a spawn-context `concurrent.futures.ProcessPoolExecutor` (the default; no
  dependency beyond the standard library).
- `RayExecutor`: Ray tasks (the ``reach-envs[ray]`` extra). ``ray.init()`` starts a local
  instance, or joins the cluster at `address` (``"auto"``, ``host:port`` or ``$RAY_ADDRESS``).
  Each job asks for its ``num_cpus`` and ``memory_mb``; a job whose worker or node died is run
  again (``max_retries``, Ray's system-failure retries); a job's own exception is not retried.

`make_executor` picks one by name (``local`` or ``ray``); without Ray installed, ``ray`` raises
`BackendUnavailable` saying how to install it.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

#: the backends `make_executor` knows
BACKENDS: tuple[str, ...] = ("local", "ray")
#: the environment variable Ray reads a cluster address from
RAY_ADDRESS_ENV = "RAY_ADDRESS"
#: Ray's retries of a job whose worker process or node died
DEFAULT_MAX_RETRIES = 3
RAY_INSTALL_HINT = "install the extra: pip install 'reach-envs[ray]' (or pip install ray)"

Setup = Callable[..., None]


class BackendUnavailable(ValueError):
    """A backend whose library is not installed (the message says how to install it; a
    `ValueError`, so the commands report it as a bad option)."""


@dataclass(frozen=True)
class Job:
    """One unit of work for an executor.

    Attributes:
        key: unique name of the job (progress bar, cancelling).
        fn: a top-level (picklable) function.
        args: its positional arguments (picklable).
        num_cpus: CPUs the job occupies (Ray schedules by it).
        memory_mb: memory the job needs, MiB (Ray schedules by it; 0: none asked).
    """

    key: str
    fn: Callable[..., Any]
    args: tuple[Any, ...] = ()
    num_cpus: float = 1.0
    memory_mb: int = 0


class Executor(Protocol):
    """What the runner and ``reach-envs train`` need of an engine."""

    #: how many jobs run at once (the local pool's workers; Ray: the cluster's CPUs)
    parallelism: int

    def run(self, jobs: Sequence[Job]) -> Iterator[tuple[Job, Any]]:
        """Run `jobs`; yield ``(job, result or exception)`` as each finishes."""
        ...

    def cancel(self, keys: Iterable[str]) -> list[str]:
        """Drop the jobs `keys` that have not started; the keys dropped."""
        ...

    def close(self) -> None:
        """Release the engine (the pool's processes; a Ray instance this executor started)."""
        ...


@dataclass
class SerialExecutor:
    """Jobs in this process, in order."""

    parallelism: int = 1
    _dropped: set[str] = field(default_factory=set)

    def run(self, jobs: Sequence[Job]) -> Iterator[tuple[Job, Any]]:
        for job in jobs:
            if job.key in self._dropped:
                continue
            try:
                result = job.fn(*job.args)
            except Exception as exc:
                result = exc
            yield job, result

    def cancel(self, keys: Iterable[str]) -> list[str]:
        keys = list(keys)
        self._dropped.update(keys)
        return keys

    def close(self) -> None:
        pass


_SETUP_DONE: set[str] = set()


def _call_with_setup(setup: tuple[Setup, tuple[Any, ...]] | None, fn: Callable, *args: Any) -> Any:
    """In a worker: run `setup` once per process (keyed by its name and arguments), then
    ``fn(*args)``."""
    if setup is not None:
        tag = f"{setup[0].__module__}.{setup[0].__qualname__}{setup[1]!r}"
        if tag not in _SETUP_DONE:
            setup[0](*setup[1])
            _SETUP_DONE.add(tag)
    return fn(*args)


class PoolExecutor:
    """Jobs in a spawn-context process pool of `workers` processes; `setup(*setup_args)` is
    the pool's initializer."""

    def __init__(
        self, workers: int, setup: Setup | None = None, setup_args: tuple[Any, ...] = ()
    ) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.parallelism = workers
        self._pool = cf.ProcessPoolExecutor(
            workers, mp_context=mp.get_context("spawn"), initializer=setup, initargs=setup_args
        )
        self._futs: dict[str, cf.Future] = {}

    def run(self, jobs: Sequence[Job]) -> Iterator[tuple[Job, Any]]:
        by_fut = {}
        for job in jobs:
            fut = self._pool.submit(job.fn, *job.args)
            self._futs[job.key] = fut
            by_fut[fut] = job
        for fut in cf.as_completed(by_fut):
            if fut.cancelled():
                continue
            exc = fut.exception()
            yield by_fut[fut], exc if exc is not None else fut.result()

    def cancel(self, keys: Iterable[str]) -> list[str]:
        return [k for k in keys if k in self._futs and self._futs[k].cancel()]

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


def import_ray() -> Any:
    """The ``ray`` module, or `BackendUnavailable` saying how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise BackendUnavailable(
            f"--backend ray needs Ray, which is not installed: {RAY_INSTALL_HINT}"
        ) from exc
    return ray


#: the environment variable naming the file that holds a cluster's authentication token
RAY_TOKEN_PATH_ENV = "RAY_AUTH_TOKEN_PATH"


def _init_ray(ray: Any, address: str, num_cpus: int | None) -> None:
    """``ray.init`` on a new local instance or the cluster at `address`; a cluster whose token
    this machine lacks (Ray's token authentication, on by default) raises `BackendUnavailable`
    naming where the token goes."""
    kwargs: dict[str, Any] = {"address": address, "include_dashboard": False}
    kwargs["log_to_driver"] = False
    if address == "local" and num_cpus is not None:
        kwargs["num_cpus"] = int(num_cpus)
    try:
        ray.init(**kwargs)
    except ray.exceptions.AuthenticationError as exc:
        raise BackendUnavailable(
            f"the Ray cluster at {address} uses token authentication and this machine has no "
            f"matching token ({str(exc).splitlines()[0]}): copy the token the cluster was started "
            f"with (`ray get-auth-token` on the head node) to ~/.ray/auth_token, or set "
            f"{RAY_TOKEN_PATH_ENV}=FILE naming a file that holds it, then run again"
        ) from exc


class RayExecutor:
    """Jobs as Ray tasks on a local instance or a cluster (see the module docstring).

    Args:
        address: ``None`` (``$RAY_ADDRESS`` if set, else a new local instance, even when a
            cluster runs here), ``"auto"`` (the cluster this machine belongs to) or
            ``host:port``.
        num_cpus: CPUs of a new local instance (None: all); ignored when joining a cluster.
        setup: run once in each Ray worker process before its first job.
        setup_args: the arguments of `setup`.
        max_retries: re-runs of a job whose worker or node died.
    """

    def __init__(
        self,
        address: str | None = None,
        *,
        num_cpus: int | None = None,
        setup: Setup | None = None,
        setup_args: tuple[Any, ...] = (),
        max_retries: int = DEFAULT_MAX_RETRIES,
    ) -> None:
        ray = import_ray()
        self._ray = ray
        address = address or os.environ.get(RAY_ADDRESS_ENV) or "local"
        self._started = not ray.is_initialized()
        if self._started:
            _init_ray(ray, address, num_cpus)
        self._setup = (setup, tuple(setup_args)) if setup is not None else None
        self._remote = ray.remote(_call_with_setup)
        self._max_retries = int(max_retries)
        self._pending: list[Job] = []
        self._dropped: set[str] = set()
        self.parallelism = max(1, int(ray.cluster_resources().get("CPU", 1)))

    def _check_feasible(self, job: Job, nodes: list[dict[str, float]]) -> None:
        """`ValueError` when no node of `nodes` (resources of the cluster's live nodes) has the
        CPUs and memory `job` asks for (Ray would otherwise wait for such a node for ever)."""
        need_mem = job.memory_mb * 2**20
        if any(r.get("CPU", 0) >= job.num_cpus and r.get("memory", 0) >= need_mem for r in nodes):
            return
        best = max((r.get("memory", 0) for r in nodes), default=0) / 2**20
        raise ValueError(
            f"job {job.key} asks for {job.num_cpus:g} CPU and {job.memory_mb} MiB, more than any "
            f"node of the Ray cluster has (largest memory: {best:.0f} MiB); start the nodes with "
            "more (`ray start --memory BYTES --num-cpus N`) or lower the task's memory_mb"
        )

    def _submit(self, job: Job) -> Any:
        opts: dict[str, Any] = {
            "num_cpus": job.num_cpus,
            "max_retries": self._max_retries,
            "retry_exceptions": False,
        }
        if job.memory_mb > 0:
            opts["memory"] = int(job.memory_mb * 2**20)
        return self._remote.options(**opts).remote(self._setup, job.fn, *job.args)

    def run(self, jobs: Sequence[Job]) -> Iterator[tuple[Job, Any]]:
        """Submit as many jobs as the cluster runs at once (twice its CPUs), more as they end, so
        that `cancel` still finds the rest unsubmitted."""
        nodes = [n["Resources"] for n in self._ray.nodes() if n.get("Alive")]
        for job in jobs:
            self._check_feasible(job, nodes)
        self._pending = list(jobs)
        running: dict[Any, Job] = {}
        while self._pending or running:
            while self._pending and len(running) < 2 * self.parallelism:
                job = self._pending.pop(0)
                if job.key not in self._dropped:
                    running[self._submit(job)] = job
            if not running:
                break
            done, _ = self._ray.wait(list(running), num_returns=1)
            job = running.pop(done[0])
            try:
                result = self._ray.get(done[0])
            except Exception as exc:  # the job raised (RayTaskError) or its worker died for good
                result = getattr(exc, "cause", None) or exc
            yield job, result

    def cancel(self, keys: Iterable[str]) -> list[str]:
        keys = set(keys)
        dropped = [j.key for j in self._pending if j.key in keys]
        self._dropped.update(dropped)
        return dropped

    def close(self) -> None:
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()


def make_executor(
    backend: str = "local",
    *,
    workers: int = 1,
    address: str | None = None,
    setup: Setup | None = None,
    setup_args: tuple[Any, ...] = (),
) -> Executor:
    """The engine `backend`: ``local`` (`SerialExecutor` for one worker, else `PoolExecutor`)
    or ``ray`` (`RayExecutor`; a new local instance gets `workers` CPUs when more than one).

    Raises:
        ValueError: an unknown backend, or `address` without ``ray``.
        BackendUnavailable: ``ray`` without Ray installed.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
    if backend == "local":
        if address is not None:
            raise ValueError("--address joins a Ray cluster: use it with --backend ray")
        if workers == 1:
            return SerialExecutor()
        return PoolExecutor(workers, setup, setup_args)
    return RayExecutor(
        address, num_cpus=workers if workers > 1 else None, setup=setup, setup_args=setup_args
    )
