"""The jailed child's first steps, before any import of the submission or of numpy.

`boot` is run by `leaderboard.jail.Jail.start` in a fresh interpreter: it joins the jail's
cgroups, enters new namespaces with a read-only view of the file system, forks the init of the
new PID namespace, drops privileges, sets the resource limits and hands the socket to
`leaderboard.child.child_main` (see `leaderboard.jail` for the whole picture). Only the
standard library is imported here.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import sys
from pathlib import Path
from typing import Any

from leaderboard.jail import ISOLATION_KEYS, NOBODY, SHM_MB, _libc, _prctl, die_with_parent

_NEWNS, _NEWUTS, _NEWIPC = 0x00020000, 0x04000000, 0x08000000
_NEWUSER, _NEWPID, _NEWNET = 0x10000000, 0x20000000, 0x40000000
_MS_RDONLY, _MS_NOSUID, _MS_NODEV, _MS_NOEXEC, _MS_REMOUNT = 1, 2, 4, 8, 32
_MS_NOATIME, _MS_NODIRATIME, _MS_BIND, _MS_REC = 1024, 2048, 4096, 16384
_MS_PRIVATE, _MS_RELATIME = 1 << 18, 1 << 21
#: statvfs flags → the mount flags a bind remount must keep (locked flags)
_KEEP = (
    (os.ST_NOSUID, _MS_NOSUID), (os.ST_NODEV, _MS_NODEV), (os.ST_NOEXEC, _MS_NOEXEC),
    (os.ST_NOATIME, _MS_NOATIME), (os.ST_NODIRATIME, _MS_NODIRATIME),
    (os.ST_RELATIME, _MS_RELATIME),
) if sys.platform.startswith("linux") else ()  # fmt: skip
_PR_SET_CHILD_SUBREAPER, _PR_SET_NO_NEW_PRIVS = 36, 38


def _unshare(flags: int) -> bool:
    try:
        return _libc().unshare(flags) == 0
    except (OSError, AttributeError):
        return False


def _mount(src: str | None, target: str, fstype: str | None, flags: int, data: str | None) -> bool:
    enc = [None if s is None else s.encode() for s in (src, target, fstype, data)]
    return _libc().mount(enc[0], enc[1], enc[2], flags, enc[3]) == 0


def _write(path: str, text: str) -> bool:
    try:
        with open(path, "w") as f:
            f.write(text)
        return True
    except OSError:
        return False


def _unshare_user(flags: int, uid_inside: int) -> bool:
    """A new user namespace (with `flags`' other namespaces) in which this process's uid/gid
    appear as `uid_inside`."""
    uid, gid = os.getuid(), os.getgid()  # (unmapped, hence unreadable, after unshare)
    if not _unshare(_NEWUSER | flags):
        return False
    _write("/proc/self/setgroups", "deny")
    _write("/proc/self/uid_map", f"{uid_inside} {uid} 1")
    _write("/proc/self/gid_map", f"{uid_inside} {gid} 1")
    return True


def _unescape(field: str) -> str:
    """A mountinfo field with its octal escapes (``\\040`` for a space...) decoded, without the
    codec machinery (whose modules may already be out of sight)."""
    parts = field.split("\\")
    out = [parts[0]]
    for part in parts[1:]:
        code = part[:3]
        out.append(chr(int(code, 8)) + part[3:] if len(code) == 3 and code.isdigit() else part)
    return "".join(out)


def _mount_points() -> list[str]:
    out = []
    for line in Path("/proc/self/mountinfo").read_text().splitlines():
        out.append(_unescape(line.split()[4]))
    return out


def _readonly_mounts(work: str) -> bool:
    """Every mount read-only except `work` (bind-mounted on itself) and a private /dev/shm;
    True when all of them are."""
    if not _mount(work, work, None, _MS_BIND | _MS_REC, None):
        return False
    for mp in _mount_points():
        if mp == work:
            continue
        try:
            st = os.statvfs(mp)
        except OSError:
            continue
        if st.f_flag & os.ST_RDONLY:
            continue
        keep = sum(ms for st_flag, ms in _KEEP if st.f_flag & st_flag)
        _mount(None, mp, None, _MS_REMOUNT | _MS_BIND | _MS_RDONLY | keep, None)
    if os.path.isdir("/dev/shm"):
        _mount("tmpfs", "/dev/shm", "tmpfs", _MS_NOSUID | _MS_NODEV, f"size={SHM_MB}m,mode=1777")
    ok = True
    for mp in _mount_points():
        with contextlib.suppress(OSError):
            if mp != work and mp != "/dev/shm" and not os.statvfs(mp).f_flag & os.ST_RDONLY:
                ok = False
    return ok


def _blocker(path: str) -> str | None:
    """The outermost directory above `path` that others may not search (e.g. ``/root``)."""
    parts = Path(path).parents
    for d in reversed(parts):
        with contextlib.suppress(OSError):
            if not os.stat(d).st_mode & 0o001:
                return str(d)
    return None


def _expose(paths: list[str]) -> None:
    """Make each of `paths` reachable for an unprivileged uid: a directory above it that others
    cannot search is covered with an empty tmpfs into which only `paths` are bind-mounted (the
    rest of that directory stays hidden)."""
    needed: dict[str, list[str]] = {}
    for p in sorted({os.path.realpath(p) for p in paths if p and os.path.exists(p)}):
        b = _blocker(p)
        if b is not None and not any(p.startswith(q + os.sep) for q in needed.get(b, [])):
            needed.setdefault(b, []).append(p)
    for b, inner in needed.items():
        if any(b.startswith(other + os.sep) for other in needed):
            continue  # inside another blocked directory: exposed with it
        fds = [os.open(p, os.O_PATH) for p in inner]
        if not _mount("tmpfs", b, "tmpfs", _MS_NOSUID | _MS_NODEV, "mode=755,size=1m"):
            continue
        ok = True
        for p, fd in zip(inner, fds, strict=True):
            try:
                if os.path.isdir(f"/proc/self/fd/{fd}"):
                    os.makedirs(p, exist_ok=True)
                else:
                    os.makedirs(os.path.dirname(p), exist_ok=True)
                    open(p, "a").close()
                ok = _mount(f"/proc/self/fd/{fd}", p, None, _MS_BIND | _MS_REC, None)
            except OSError:
                ok = False
            if not ok:
                break
        for fd in fds:
            os.close(fd)
        if not ok:  # back to the directory as it was (MNT_DETACH)
            _libc().umount2(b.encode(), 2)


def _hide(paths: list[str]) -> bool:
    """Cover each of `paths`: ``/dev/null`` bound over a file, an empty tmpfs over a folder.
    True when all of them are covered."""
    ok = True
    for p in paths:
        if os.path.isdir(p):
            ok &= _mount("tmpfs", p, "tmpfs", _MS_NOSUID | _MS_NODEV, "mode=700,size=4k")
        elif os.path.exists(p):
            ok &= _mount("/dev/null", p, None, _MS_BIND, None)
    return ok


def _enter_namespaces(facts: dict[str, bool], root: bool, c: dict[str, Any]) -> None:
    """New mount, network, PID, IPC and UTS namespaces (and a user namespace when not root);
    the paths of ``c["expose"]`` made readable, those of ``c["hide"]`` covered, every mount
    read-only but the working directory. Records what held in `facts`."""
    base = _NEWNS | _NEWNET | _NEWPID | _NEWIPC | _NEWUTS
    if not root:
        if _unshare_user(base, 0):
            facts["userns"] = True
        elif not _unshare(base):  # without a user namespace a non-root user cannot unshare
            return
    elif not _unshare(base):
        return
    facts["netns"] = facts["pidns"] = True
    if _mount(None, "/", None, _MS_REC | _MS_PRIVATE, None):
        _expose(list(c["expose"]))
        facts["secrets_hidden"] = _hide(list(c["hide"]))
    work = os.path.realpath(os.getcwd())
    facts["readonly_fs"] = _readonly_mounts(work)
    os.chdir(work)  # onto the writable bind mount (the old cwd is the read-only one below it)


def _drop_privileges(facts: dict[str, bool], root: bool) -> None:
    """Root: drop to `NOBODY`. In a user namespace: a nested one (no capability over the
    read-only mounts). Records whether the child now runs unprivileged."""
    if root:
        try:
            os.setgroups([])
            os.setgid(NOBODY)
            os.setuid(NOBODY)
        except OSError:
            return
    elif facts["userns"]:
        _unshare_user(0, NOBODY)
    facts["uid_drop"] = os.geteuid() != 0


def _set_rlimits(facts: dict[str, bool], c: dict[str, Any]) -> None:
    import resource

    limits = [(resource.RLIMIT_CORE, 0), (resource.RLIMIT_FSIZE, int(c["fsize_mb"]) << 20)]
    if c["memory_mb"] > 0:
        limits.append((resource.RLIMIT_AS, int(c["memory_mb"]) << 20))
    if os.geteuid() != 0:  # root ignores RLIMIT_NPROC
        limits.append((resource.RLIMIT_NPROC, int(c["nproc"])))
    for res, value in limits:
        with contextlib.suppress(OSError, ValueError):
            resource.setrlimit(res, (value, value))
            if res == resource.RLIMIT_NPROC:
                facts["pids_cap"] = True


def _wait_and_exit(pid: int) -> None:
    """The outer process: wait for the namespace's init, then exit the way it did."""
    while True:
        try:
            _, status = os.waitpid(pid, 0)
            break
        except ChildProcessError:
            os._exit(1)
        except InterruptedError:
            continue
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        signal.signal(sig, signal.SIG_DFL)
        os.kill(os.getpid(), sig)
        os._exit(128 + sig)
    os._exit(os.WEXITSTATUS(status) if os.WIFEXITED(status) else 1)


def boot(c: dict[str, Any]) -> None:
    """Entry point of the jailed child (see the module docstring); never returns."""
    linux = sys.platform.startswith("linux")
    facts = dict.fromkeys(ISOLATION_KEYS, False)
    if linux:
        die_with_parent(signal.SIGKILL)
        if os.getppid() != c["parent"]:
            os._exit(1)
        for procs in c["cgroups"]:
            _write(procs, str(os.getpid()))
        root = os.geteuid() == 0
        _enter_namespaces(facts, root, c)
        die_with_parent(signal.SIGKILL)  # (a new user namespace clears it)
        if os.getppid() != c["parent"]:
            os._exit(1)
        if facts["pidns"]:
            alive_r, alive_w = os.pipe()
            pid = os.fork()
            if pid:  # the outer process waits; the init (PID 1) serves
                os.close(alive_r)
                os.close(int(c["fd"]))
                _wait_and_exit(pid)
            os.close(alive_w)
            _mount("proc", "/proc", "proc", _MS_NOSUID | _MS_NODEV | _MS_NOEXEC, None)
        else:
            _prctl(_PR_SET_CHILD_SUBREAPER, 1)  # orphans stay in reach of `Jail.kill`
        _drop_privileges(facts, root)
        die_with_parent(signal.SIGKILL)  # (cleared by the credential changes above)
        if facts["pidns"] and select.select([alive_r], [], [], 0)[0]:
            os._exit(1)  # the outer process died before the line above
        _prctl(_PR_SET_NO_NEW_PRIVS, 1)
        _set_rlimits(facts, c)
    from multiprocessing.connection import Connection

    from leaderboard.child import child_main

    child_main(Connection(int(c["fd"])), facts)
    os._exit(0)
