"""The jailed child's first steps, before any import of the submission or of numpy.

`boot` is run by `leaderboard.trust.jail.Jail.start` in a fresh interpreter: it joins the jail's
cgroups, enters new namespaces, forks the init of the new PID namespace, moves into an allow-listed,
read-only root (`_build_root`; it fails closed), drops privileges, sets the resource limits and
hands the socket to `leaderboard.trust.child.child_main` (see `leaderboard.trust.jail` for the whole
picture). Only the standard library is imported here.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import stat
import sys
from pathlib import Path
from typing import Any

from leaderboard.trust.jail import ISOLATION_KEYS, NOBODY, SHM_MB, _libc, _prctl, die_with_parent

_NEWNS, _NEWUTS, _NEWIPC = 0x00020000, 0x04000000, 0x08000000
_NEWUSER, _NEWPID, _NEWNET = 0x10000000, 0x20000000, 0x40000000
_MS_RDONLY, _MS_NOSUID, _MS_NODEV, _MS_NOEXEC, _MS_REMOUNT = 1, 2, 4, 8, 32
_MS_NOATIME, _MS_NODIRATIME, _MS_BIND, _MS_REC = 1024, 2048, 4096, 16384
_MS_PRIVATE, _MS_RELATIME = 1 << 18, 1 << 21
#: statvfs flags → the mount flags a bind remount must keep (locked flags)
_KEEP = (
    (
        (os.ST_NOSUID, _MS_NOSUID),
        (os.ST_NODEV, _MS_NODEV),
        (os.ST_NOEXEC, _MS_NOEXEC),
        (os.ST_NOATIME, _MS_NOATIME),
        (os.ST_NODIRATIME, _MS_NODIRATIME),
        (os.ST_RELATIME, _MS_RELATIME),
    )
    if sys.platform.startswith("linux")
    else ()
)
_PR_SET_CHILD_SUBREAPER, _PR_SET_NO_NEW_PRIVS = 36, 38
#: the ``pivot_root`` system call's number per machine
_PIVOT_ROOT = {"x86_64": 155, "aarch64": 41, "i686": 217, "ppc64le": 203, "s390x": 217}
#: host paths every child sees read-only besides the interpreter and ``sys.path``: the system
#: programs and shared libraries, the loader's cache, the time zone and the CPU list
SYSTEM_PATHS: tuple[str, ...] = (
    "/usr",
    "/etc/ld.so.cache",
    "/etc/ld.so.conf",
    "/etc/ld.so.conf.d",
    "/etc/localtime",
    "/sys/devices/system/cpu",
)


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


def _readonly_rest(writable: set[str]) -> bool:
    """Every mount of the (new) root read-only except `writable`; True when all of them are."""
    for mp in _mount_points():
        if mp in writable:
            continue
        try:
            st = os.statvfs(mp)
        except OSError:
            continue
        if st.f_flag & os.ST_RDONLY:
            continue
        keep = sum(ms for st_flag, ms in _KEEP if st.f_flag & st_flag)
        _mount(None, mp, None, _MS_REMOUNT | _MS_BIND | _MS_RDONLY | keep, None)
    ok = True
    for mp in _mount_points():
        with contextlib.suppress(OSError):
            if mp not in writable and not os.statvfs(mp).f_flag & os.ST_RDONLY:
                ok = False
    return ok


def _bind(src: str, root: str) -> bool:
    """Bind `src` (a file or a folder of the host) at the same path below `root`."""
    dst = root + src
    try:
        if os.path.isdir(src):
            os.makedirs(dst, exist_ok=True)
        else:
            os.makedirs(os.path.dirname(dst), exist_ok=True)
            open(dst, "a").close()
    except OSError:
        return False
    return _mount(src, dst, None, _MS_BIND | _MS_REC, None)


def _copy_in(src: str, root: str, cap_mb: int) -> bool:
    """A read-only snapshot of the folder `src` at the same path below `root`: a tmpfs of
    `cap_mb` MiB holding a copy of its files (readable by the child's unprivileged uid whatever
    their modes on the host). The walk holds each folder open and opens names relative to it
    with ``O_NOFOLLOW`` (`os.fwalk`), so a name swapped for a link while it runs is refused, not
    followed; symbolic links are copied as links, hard links and special files refused."""
    dst = root + src
    if not os.path.isdir(src) or not _tmpfs(dst, cap_mb, "755"):
        return False
    try:
        for here, dirs, files, dir_fd in os.fwalk(src, follow_symlinks=False):
            out = dst + here[len(src) :]
            for name in dirs + files:  # `dirs` holds links to folders too (never entered)
                _copy_entry(name, dir_fd, os.path.join(out, name))
    except OSError:
        return False
    return _mount(None, dst, None, _MS_REMOUNT | _MS_RDONLY | _MS_NOSUID | _MS_NODEV, None)


def _copy_entry(name: str, dir_fd: int, dst: str) -> None:
    """Copy the entry `name` of the open folder `dir_fd` to `dst`: a symbolic link as a link, a
    folder as an empty folder, a regular file with one name by its bytes, special files
    skipped; `OSError` when the file has other names or changed kind between the look and the
    open (fail closed)."""
    st = os.stat(name, dir_fd=dir_fd, follow_symlinks=False)
    if stat.S_ISLNK(st.st_mode):
        os.symlink(os.readlink(name, dir_fd=dir_fd), dst)
        return
    if stat.S_ISDIR(st.st_mode):
        os.mkdir(dst, 0o755)  # its entries follow as `os.fwalk` enters it
        return
    if not stat.S_ISREG(st.st_mode):
        return  # a pipe, socket or device: nothing a submission can import
    src = os.open(name, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK, dir_fd=dir_fd)
    try:
        st = os.fstat(src)
        if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
            raise OSError(f"{name}: not a regular file with one name")
        fd = os.open(dst, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        try:
            while chunk := os.read(src, 1 << 20):
                os.write(fd, chunk)
        finally:
            os.close(fd)
    finally:
        os.close(src)


def _allowed(paths: list[str]) -> list[str]:
    """The existing real paths of `paths`, without those inside another one, sorted."""
    real = sorted({os.path.realpath(p) for p in paths if p and os.path.exists(p)})
    out: list[str] = []
    for p in real:
        if not any(p == q or p.startswith(q.rstrip("/") + "/") for q in out):
            out.append(p)
    return out


def _links(root: str) -> None:
    """The host's top-level symbolic links into the allowed folders (``/lib -> usr/lib``...)."""
    for name in ("bin", "sbin", "lib", "lib32", "lib64", "libx32"):
        host = f"/{name}"
        if os.path.islink(host) and not os.path.lexists(root + host):
            with contextlib.suppress(OSError):
                os.symlink(os.readlink(host), root + host)


def _tmpfs(path: str, mb: int, mode: str) -> bool:
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return False
    return _mount("tmpfs", path, "tmpfs", _MS_NOSUID | _MS_NODEV, f"size={mb}m,mode={mode}")


def _pivot(root: str) -> bool:
    """Make `root` the process's ``/`` and detach the host's tree that was below it."""
    nr = _PIVOT_ROOT.get(os.uname().machine)
    if nr is None:
        return False
    os.chdir(root)
    if _libc().syscall(nr, b".", b".") != 0:
        return False
    _libc().umount2(b".", 2)  # the old root, stacked on "." by pivot_root(".", ".") (MNT_DETACH)
    os.chdir("/")
    return True


def _build_root(facts: dict[str, bool], c: dict[str, Any]) -> None:
    """The child's whole file system, by allow-list: a small tmpfs root into which only the
    paths of ``c["expose"]`` (the interpreter, ``sys.path``, the project's packages) and
    `SYSTEM_PATHS`, a snapshot of each folder of ``c["copy"]`` (the submission's own),
    ``/dev/null|zero|urandom|random`` and this PID namespace's ``/proc`` go, all read-only;
    a private ``/dev/shm`` and the working folder (``$HOME``) are size-capped tmpfs. The
    paths of ``c["hide"]`` are covered where they fall inside an allowed folder. Records
    ``allowlist_fs``, ``work_tmpfs``, ``secrets_hidden`` and ``readonly_fs`` in `facts`;
    exits (`_refuse`) when any part cannot be made."""
    root, work = c["root"], c["work"]
    if not _mount("tmpfs", root, "tmpfs", _MS_NOSUID | _MS_NODEV, "mode=755,size=4m"):
        _refuse("cannot mount its root tmpfs")
    ok = all(_bind(p, root) for p in _allowed([*c["expose"], *SYSTEM_PATHS]))
    for p in c["copy"]:
        if not _copy_in(os.path.realpath(p), root, int(c["copy_mb"])):
            _refuse(
                f"cannot snapshot {p} (more than {c['copy_mb']} MiB, unreadable, a hard link, "
                "or changed while it was copied); put the submission and the files it needs "
                "in a folder of their own"
            )
    for dev in ("null", "zero", "urandom", "random"):
        ok &= _bind(f"/dev/{dev}", root)
    ok &= _bind("/proc", root) and _tmpfs(root + "/dev/shm", SHM_MB, "1777")
    facts["work_tmpfs"] = _tmpfs(root + work, int(c["work_mb"]), "1777")
    _links(root)
    facts["secrets_hidden"] = _hide([root + p for p in c["hide"] if os.path.lexists(root + p)])
    if not (ok and facts["work_tmpfs"] and _pivot(root)):
        _refuse("cannot bind the runtime, the devices or its working folder into its root")
    facts["allowlist_fs"] = True
    facts["readonly_fs"] = _readonly_rest({work, "/dev/shm"})
    os.chdir(work)


def _refuse(why: str) -> None:
    """Fail closed: in its own mount namespace the child runs on the allow-listed root or not
    at all (the parent reports the exit with this line of output)."""
    os.write(2, f"the jail could not build the child's file system: {why}\n".encode())
    os._exit(70)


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


def _enter_namespaces(facts: dict[str, bool], root: bool) -> bool:
    """New mount, network, PID, IPC and UTS namespaces (and a user namespace when not root),
    every mount private. Records what held in `facts`; True when the mount namespace is ours."""
    base = _NEWNS | _NEWNET | _NEWPID | _NEWIPC | _NEWUTS
    if not root:
        if _unshare_user(base, 0):
            facts["userns"] = True
        elif not _unshare(base):  # without a user namespace a non-root user cannot unshare
            return False
    elif not _unshare(base):
        return False
    facts["netns"] = facts["pidns"] = True
    return _mount(None, "/", None, _MS_REC | _MS_PRIVATE, None)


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
        own_mounts = _enter_namespaces(facts, root)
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
            if own_mounts:
                _build_root(facts, c)
        else:
            _prctl(_PR_SET_CHILD_SUBREAPER, 1)  # orphans stay in reach of `Jail.kill`
        _drop_privileges(facts, root)
        die_with_parent(signal.SIGKILL)  # (cleared by the credential changes above)
        if facts["pidns"] and select.select([alive_r], [], [], 0)[0]:
            os._exit(1)  # the outer process died before the line above
        _prctl(_PR_SET_NO_NEW_PRIVS, 1)
        _set_rlimits(facts, c)
    from multiprocessing.connection import Connection

    from leaderboard.trust.child import child_main

    child_main(Connection(int(c["fd"])), facts)
    os._exit(0)
