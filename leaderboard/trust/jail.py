"""Process isolation of a sandboxed submission (Linux; elsewhere only the limits that exist).

`Jail.start` runs a fresh interpreter (``fork`` + ``exec``: the child inherits none of the
parent's memory) in its own session and process group, with the secret scrubbed from its
environment, a private temporary directory as its working directory, its stdout/stderr drained
into a size-capped file, and a socket to the parent. Before any other import the child
(`leaderboard.trust.jailboot.boot`)

1. joins the jail's cgroups (memory and process caps of the whole process tree, created by the
   parent where the kernel allows: cgroup v2 ``memory.max``/``pids.max`` or v1
   ``memory.limit_in_bytes``/``pids.max``);
2. enters new mount, network, PID, IPC and UTS namespaces (``unshare`` via ctypes; as non-root
   with a new user namespace): no network, and a file system by allow-list (``pivot_root``
   into a fresh tmpfs): the interpreter, ``sys.path``, the project's packages and the system
   libraries read-only, a read-only snapshot of the submission's folder, ``/proc`` of its PID
   namespace, four devices, a private ``/dev/shm`` and a size-capped tmpfs as its working
   folder; the paths given to `hide` (key and secret files, the leaderboard home) are covered
   where they fall inside an allowed folder. It fails closed when that root cannot be built;
3. forks the process that will serve the parent: PID 1 of the new PID namespace, so when it
   dies the kernel kills every process the submission started, ``setsid`` or not. It drops to
   the unprivileged uid ``nobody`` (65534) when started as root (in a nested user namespace
   without any capability over the mounts otherwise), dies with its parent
   (``PR_SET_PDEATHSIG``), sets ``RLIMIT_AS``/``RLIMIT_NPROC``/``RLIMIT_FSIZE``, then hands the
   socket to `leaderboard.trust.child.child_main`.

`Jail.kill` kills the group (``killpg``), every process of the cgroups and the namespace's
init; without a memory cgroup the parent watches the summed resident memory of the tree instead.
`Jail.arm` sets the watchdog that kills the tree at the cell's wall-clock limit.
`Jail.isolation` says which of these held. Only the standard library is imported here.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import json
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from leaderboard.trust.jail_procs import _cgroups, _rss_mb, tree
from leaderboard.trust.jail_sweep import PREFIX, sweep_stale

#: the facts `Jail.isolation` reports, in order
ISOLATION_KEYS: tuple[str, ...] = (
    "session",
    "pidns",
    "userns",
    "netns",
    "uid_drop",
    "readonly_fs",
    "memory_tree",
    "pids_cap",
    "output_cap",
    "secrets_hidden",
    "allowlist_fs",
    "work_tmpfs",
    "watchdog",
)
#: the facts an official run needs (``userns`` is only needed by a non-root parent, which
#: cannot get the others without it)
REQUIRED_KEYS: tuple[str, ...] = tuple(k for k in ISOLATION_KEYS if k != "userns")
#: environment variables never passed to the child
SECRET_ENV: tuple[str, ...] = ("REACH_LEADERBOARD_SECRET",)
#: the parent's variables the child gets, by allow-list (an operator's tokens, credentials and
#: settings in the environment never reach a submission): the search path and locale, and the
#: numerical libraries' own knobs (threads; the kernel pins of `baselines.determinism`)
CHILD_ENV_NAMES = tuple(
    "PATH LANG LANGUAGE TZ TERM LD_LIBRARY_PATH PYTHONHASHSEED PYTHONUTF8 PYTHONIOENCODING".split()
)
CHILD_ENV_PREFIXES = tuple("LC_ OMP_ KMP_ MKL_ OPENBLAS_ ATEN_ ONEDNN_".split())
#: a comma-separated list of further variable names the operator passes to the child
CHILD_ENV_EXTRA = "REACH_LEADERBOARD_CHILD_ENV"
#: variables naming a folder to write in, all set to the child's working folder (a parent's
#: torch sets its compile cache's folder in the environment its children inherit)
HOME_ENV: tuple[str, ...] = (
    "HOME",
    "TMPDIR",
    "TMP",
    "TEMP",
    "MPLCONFIGDIR",
    "XDG_CACHE_HOME",
    "XDG_CONFIG_HOME",
    "XDG_DATA_HOME",
    "TORCHINDUCTOR_CACHE_DIR",
    "TRITON_CACHE_DIR",
    "TORCH_HOME",
)
#: the unprivileged uid/gid the child runs as when the parent is root
NOBODY = 65534
#: processes and threads of one jail (cgroup ``pids.max`` and ``RLIMIT_NPROC``)
DEFAULT_NPROC = 128
#: largest file the child may write, MiB (``RLIMIT_FSIZE``)
DEFAULT_FSIZE_MB = 512
#: bytes of the child's stdout + stderr kept (the rest is read and dropped)
OUTPUT_CAP_BYTES = 256 << 10
#: size of the child's private ``/dev/shm``, MiB
SHM_MB = 64
#: size of the child's working folder (its ``$HOME`` and temporary files, a tmpfs), MiB
DEFAULT_WORK_MB = 512
#: largest snapshot of a submission's folder in its child (a read-only tmpfs), MiB
COPY_MB = 256
#: the project's packages, bound read-only into every child (an editable install maps them
#: outside ``sys.path``)
PACKAGES: tuple[str, ...] = ("leaderboard", "baselines", "human_models", "reach_envs")
#: seconds between two checks of the tree's memory when no memory cgroup could be made
WATCH_S = 0.05

_PR_SET_PDEATHSIG = 1
_BOOT = (
    "import json,sys;c=json.loads(sys.argv[1]);sys.path[:]=c['path'];"
    "from leaderboard.trust.jailboot import boot;boot(c)"
)


def _libc() -> Any:
    return ctypes.CDLL(None, use_errno=True)


def _prctl(option: int, arg: int) -> bool:
    try:
        return _libc().prctl(option, arg, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """Linux: have the kernel send this process `sig` when its parent dies
    (``prctl(PR_SET_PDEATHSIG)``), so killing a leaderboard run leaves no worker or sandbox
    process behind blocked on its pipe. Elsewhere (or without libc) a no-op."""
    if sys.platform.startswith("linux"):
        _prctl(_PR_SET_PDEATHSIG, int(sig))


_HIDDEN: set[str] = set()
#: covered in every child besides the paths given to `hide` (where they fall inside a folder the
#: child may read): the leaderboard's configuration folder (key and secret files), the key file
#: named by the environment, the leaderboard's home (results, cell cache)
DEFAULT_HIDDEN: tuple[str, ...] = (
    "~/.config/reach-envs",
    "$REACH_LEADERBOARD_KEY",
    "$REACH_LEADERBOARD_HOME",
    "reach-leaderboard",
)


def hide(path: str | os.PathLike[str]) -> None:
    """Cover `path` (a key or secret file of the leaderboard, or a folder of them) in every jail
    started afterwards: the child sees an empty file or folder there, even where it runs with
    the parent's uid (a user namespace of a non-root parent)."""
    _HIDDEN.add(os.path.realpath(path))


def _default_hidden() -> set[str]:
    out = set()
    for p in DEFAULT_HIDDEN:
        path = os.path.expandvars(os.path.expanduser(p))
        if path and "$" not in path and os.path.exists(path):
            out.add(os.path.realpath(path))
    return out


def _package_dirs() -> list[str]:
    """The folders of the project's packages (`PACKAGES`), found without importing them."""
    import importlib.util

    out: list[str] = []
    for name in PACKAGES:
        with contextlib.suppress(ImportError, ValueError):
            spec = importlib.util.find_spec(name)
            out += list(spec.submodule_search_locations or []) if spec else []
    return out


_LEFTOVER: list[Path] = []
_LIVE: set[Jail] = set()


@atexit.register
def _at_exit() -> None:
    """Kill the jails still running when the parent exits normally (a parent killed by a
    signal relies on ``PR_SET_PDEATHSIG``) and remove leftover cgroups."""
    for jail in list(_LIVE):
        jail.kill()
    for group in _LEFTOVER:
        with contextlib.suppress(OSError):
            group.rmdir()


def child_env(home: str) -> dict[str, str]:
    """The child's environment: the parent's variables of `CHILD_ENV_NAMES` and
    `CHILD_ENV_PREFIXES` and those `CHILD_ENV_EXTRA` lists (never `SECRET_ENV`), home, temporary
    files and every cache folder (`HOME_ENV`) in the working directory `home` (the only folder
    the child may write), one BLAS/OpenMP thread, no bytecode writes."""
    extra = {n.strip() for n in os.environ.get(CHILD_ENV_EXTRA, "").split(",") if n.strip()}
    env = {
        k: v
        for k, v in os.environ.items()
        if (k in CHILD_ENV_NAMES or k.startswith(CHILD_ENV_PREFIXES) or k in extra)
        and k not in SECRET_ENV
    }
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("MKL_NUM_THREADS", "1")
    for key in HOME_ENV:
        env[key] = home
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


class Jail:
    """The parent's side of one jailed child process (see the module docstring).

    Attributes:
        memory_mb: memory of the whole tree (and RLIMIT_AS of each process), MiB; 0 = none.
        proc: the child (`subprocess.Popen`) once started.
        output_bytes: bytes the child wrote to stdout/stderr (all of them, kept or not).
        memory_exceeded: the parent's watch killed the tree for memory beyond `memory_mb`.
        work_mb: size of the child's working folder (a tmpfs), MiB.
        watchdog_fired: the watchdog (`arm`) killed the tree at its deadline.
    """

    def __init__(
        self,
        memory_mb: int,
        *,
        nproc: int = DEFAULT_NPROC,
        fsize_mb: int = DEFAULT_FSIZE_MB,
        output_cap: int = OUTPUT_CAP_BYTES,
        work_mb: int = DEFAULT_WORK_MB,
    ) -> None:
        self.memory_mb, self.nproc, self.fsize_mb = int(memory_mb), int(nproc), int(fsize_mb)
        self.output_cap, self.work_mb = int(output_cap), int(work_mb)
        self.watchdog_fired = False
        self._kill_at: float | None = None
        self._wake = threading.Event()
        self._watchdog: threading.Thread | None = None
        self.proc: subprocess.Popen[bytes] | None = None
        self.output_bytes = 0
        self.memory_exceeded = False
        self.groups: dict[str, Path] = {}
        self._dir: Path | None = None
        self._drain: threading.Thread | None = None

    @property
    def workdir(self) -> Path | None:
        """The child's private working directory (removed by `kill`)."""
        return None if self._dir is None else self._dir / "work"

    def start(self, expose: tuple[str, ...] = ()) -> socket.socket:
        """Start the child; returns the parent's end of the socket to it. `expose`: folders
        the child must read besides the interpreter, ``sys.path`` and the project's packages
        (a submission's own folder, a run folder): each is a read-only snapshot of at most
        `COPY_MB` MiB in the child, whatever the modes of the folders above it."""
        if sys.platform.startswith("linux"):
            sweep_stale()
        self._dir = Path(tempfile.mkdtemp(prefix=f"{PREFIX}{os.getpid()}-"))
        work = self._dir / "work"
        work.mkdir()
        (self._dir / "root").mkdir()
        root = hasattr(os, "geteuid") and os.geteuid() == 0
        if root:
            os.chown(work, NOBODY, NOBODY)
            os.chmod(self._dir, 0o711)
        if sys.platform.startswith("linux"):
            self.groups = _cgroups(self.memory_mb, self.nproc, self._dir.name)
        ours, theirs = socket.socketpair()
        out_r, out_w = os.pipe()
        cfg = {
            "path": [os.path.abspath(p) if os.path.exists(p) else p for p in sys.path],
            "expose": [sys.base_prefix, sys.prefix, *sys.path, *_package_dirs()],
            "copy": [str(p) for p in expose],
            "copy_mb": COPY_MB,
            "root": str(self._dir / "root"),
            "work": os.path.realpath(work),
            "work_mb": self.work_mb,
            "hide": sorted(_HIDDEN | _default_hidden()),
            "fd": theirs.fileno(),
            "parent": os.getpid(),
            "cgroups": [str(g / "cgroup.procs") for g in self.groups.values()],
            "memory_mb": self.memory_mb,
            "nproc": self.nproc,
            "fsize_mb": self.fsize_mb,
        }
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-c", _BOOT, json.dumps(cfg)],
                cwd=work,
                env=child_env(str(work)),
                stdin=subprocess.DEVNULL,
                stdout=out_w,
                stderr=out_w,
                pass_fds=(theirs.fileno(),),
                start_new_session=True,
            )
        finally:
            theirs.close()
            os.close(out_w)
        _LIVE.add(self)
        watch = self.memory_mb > 0 and "memory" not in self.groups
        self._drain = threading.Thread(target=self._drain_output, args=(out_r, watch), daemon=True)
        self._drain.start()
        return ours

    def arm(self, deadline: float | None) -> None:
        """Kill the whole tree at `deadline` (``time.monotonic`` seconds; None disarms),
        whatever the child does with signals; arming again moves the deadline."""
        self._kill_at = deadline
        if self._watchdog is None and deadline is not None:
            self._watchdog = threading.Thread(target=self._watch, daemon=True)
            self._watchdog.start()
        self._wake.set()

    def _watch(self) -> None:
        while self.proc is not None and self.proc.poll() is None:
            at = self._kill_at
            if at is not None and time.monotonic() >= at:
                self.watchdog_fired = True
                self._kill_all()
                return
            self._wake.wait(1.0 if at is None else min(1.0, max(0.0, at - time.monotonic())))
            self._wake.clear()

    def _drain_output(self, fd: int, watch: bool) -> None:
        """Keep the first `output_cap` bytes of the child's output in ``output.log``, drop the
        rest; without a memory cgroup, kill the tree when its resident memory exceeds the
        limit."""
        assert self._dir is not None and self.proc is not None
        with open(self._dir / "output.log", "wb", buffering=0) as log:
            while True:
                ready, _, _ = select.select([fd], [], [], WATCH_S)
                if ready:
                    chunk = os.read(fd, 1 << 16)
                    if not chunk:
                        break
                    keep = self.output_cap - self.output_bytes
                    if keep > 0:
                        log.write(chunk[:keep])
                    self.output_bytes += len(chunk)
                if watch and _rss_mb(tree(self.proc.pid)) > self.memory_mb:  # output or not
                    self.memory_exceeded = True
                    self._kill_all()
        os.close(fd)

    def output(self, tail: int = 2000) -> str:
        """The last `tail` characters of the kept output."""
        if self._drain is not None:
            self._drain.join(timeout=1.0)
        try:
            assert self._dir is not None
            data = (self._dir / "output.log").read_bytes()
        except (OSError, AssertionError):
            return ""
        return data.decode(errors="replace")[-tail:]

    def peak_memory_mb(self) -> float | None:
        """Peak memory of the whole tree (memory cgroup), MiB; None without one."""
        g = self.groups.get("memory")
        for name in ("memory.peak", "memory.max_usage_in_bytes"):
            with contextlib.suppress(OSError, ValueError, TypeError):
                return int((g / name).read_text()) / 2**20  # type: ignore[operator]
        return None

    def oom_killed(self) -> bool:
        """The memory cgroup's limit was hit (an OOM kill or a failed charge) or the parent's
        watch killed the tree."""
        g = self.groups.get("memory")
        if self.memory_exceeded:
            return True
        for name in ("memory.events", "memory.oom_control"):
            with contextlib.suppress(OSError, TypeError):
                for line in (g / name).read_text().splitlines():  # type: ignore[operator]
                    key, _, val = line.partition(" ")
                    if key == "oom_kill" and int(val) > 0:
                        return True
        with contextlib.suppress(OSError, TypeError, ValueError):
            return int((g / "memory.failcnt").read_text()) > 0  # type: ignore[operator]
        return False

    def exit_cause(self, phase: str, target: str) -> tuple[str, str]:
        """(cause, detail) of a child that closed its socket during `phase`: memory (an
        out-of-memory kill, or SIGKILL under a memory limit without a cgroup to tell), an exit
        without a reply (``os_exit``), or a signal (``crash``); with its last output."""
        code = self.wait(2.0)
        out = self.output(600).strip()
        tail = f"; its last output: {out!r}" if out else ""
        if self.oom_killed() or (code == -9 and self.memory_mb > 0 and "memory" not in self.groups):
            return "memory", (
                f"the child was killed during {phase}() for memory beyond the "
                f"{self.memory_mb} MiB limit of its whole process tree"
            )
        if code is not None and code >= 0:
            return "os_exit", (
                f"{target}: the child exited with status {code} during {phase}() without "
                f"replying{tail}"
            )
        if code is None:
            how = "did not exit"
        else:
            try:
                how = f"was killed by {signal.Signals(-code).name}"
            except ValueError:
                how = f"was killed by signal {-code}"
        return "crash", f"the child process {how} during {phase}(){tail}"

    def _kill_all(self) -> None:
        """SIGKILL the process group, the child and every process of the jail's cgroups."""
        if self.proc is None:
            return
        with contextlib.suppress(OSError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        for pid in tree(self.proc.pid):
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        for group in self.groups.values():
            with contextlib.suppress(OSError, ValueError):
                for member in (group / "cgroup.procs").read_text().split():
                    with contextlib.suppress(OSError):
                        os.kill(int(member), signal.SIGKILL)

    def wait(self, timeout: float) -> int | None:
        """The child's exit status after at most `timeout` seconds (None: still running)."""
        if self.proc is None:
            return None
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def kill(self) -> None:
        """Kill the whole tree, wait for it, remove the cgroups and the working directory."""
        if self.proc is not None:
            self._kill_all()
            self.wait(5.0)
        if self._drain is not None:
            self._drain.join(timeout=2.0)
        for group in self.groups.values():
            for _ in range(100):  # the namespace's processes may take a moment to go
                try:
                    group.rmdir()
                    break
                except FileNotFoundError:
                    break
                except OSError:
                    self._kill_all()
                    time.sleep(0.03)
            else:
                _LEFTOVER.append(group)  # retried at exit, or swept by the next run
        self.groups = {}
        _LIVE.discard(self)
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)

    def isolation(self, child_facts: dict[str, Any]) -> dict[str, bool]:
        """Which isolation held: the child's report of its namespaces, uid and mounts (sent
        before the submission is imported), with what the parent checks itself."""
        facts = {k: bool(child_facts.get(k, False)) for k in ISOLATION_KEYS}
        if self.proc is not None:
            with contextlib.suppress(OSError):
                facts["session"] = os.getsid(self.proc.pid) == self.proc.pid
        facts["memory_tree"] = self.memory_mb > 0  # a memory cgroup, or the parent's watch
        facts["pids_cap"] = facts["pids_cap"] or "pids" in self.groups
        facts["output_cap"] = self._drain is not None
        facts["watchdog"] = self._watchdog is not None
        return facts
