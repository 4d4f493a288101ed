"""Whether this machine gives an official run the whole jail, checked before it starts.

`probe_isolation` starts one jailed child (before any submission code exists) and returns the
facts of `leaderboard.trust.jail.ISOLATION_KEYS` it reports. `check_official_isolation` refuses a
sealed run when one of `leaderboard.trust.jail.REQUIRED_KEYS` did not hold (no user namespaces, no
cgroups, a kernel without ``pivot_root``...), unless the operator accepts a weaker jail
(``--allow-weak-isolation``): each record then carries its facts and the board names what is
missing (`leaderboard.publish.board_tables.provenance`).
"""

from __future__ import annotations

from leaderboard.trust.jail import REQUIRED_KEYS

#: what each missing fact means, for the refusal's message
_MEANING = {
    "session": "own session",
    "pidns": "PID namespace",
    "netns": "network namespace",
    "uid_drop": "unprivileged uid",
    "readonly_fs": "read-only mounts",
    "memory_tree": "memory limit",
    "pids_cap": "process cap",
    "output_cap": "output cap",
    "secrets_hidden": "hidden key files",
    "allowlist_fs": "allow-listed file system",
    "work_tmpfs": "size-capped working folder",
    "watchdog": "wall-clock watchdog",
}


class WeakIsolationError(ValueError):
    """An official run was asked for on a machine whose jail lacks some isolation."""


def probe_isolation(timeout_s: float = 60.0) -> dict[str, bool]:
    """The isolation facts of a jailed child started now (the built-in ``random`` reference,
    never a submission's code)."""
    from leaderboard.trust.sandbox import DEFAULT_MEMORY_MB, FactorySpec, Limits, SandboxedPredictor

    limits = Limits(timeout_s, DEFAULT_MEMORY_MB)
    with SandboxedPredictor(FactorySpec.builtin("random"), limits) as sb:
        return dict(sb.isolation)


def missing_isolation(facts: dict[str, bool]) -> list[str]:
    """The `REQUIRED_KEYS` that `facts` does not report as held."""
    return [k for k in REQUIRED_KEYS if not facts.get(k)]


def check_official_isolation(allow_weak: bool, facts: dict[str, bool] | None = None) -> list[str]:
    """The missing isolation of this machine's jail (`probe_isolation` unless `facts` are
    given); raises `WeakIsolationError` naming it and the fix when any is missing and
    `allow_weak` is False."""
    missing = missing_isolation(probe_isolation() if facts is None else facts)
    if missing and not allow_weak:
        what = ", ".join(f"{k} ({_MEANING.get(k, k)})" for k in missing)
        raise WeakIsolationError(
            f"an official (sealed) run needs the whole jail, and this machine's lacks: {what}. "
            "Enable what is missing (unprivileged user namespaces, cgroup delegation, a Linux "
            "kernel with mount namespaces), or pass --allow-weak-isolation: every record and "
            "the board then name what was missing"
        )
    return missing
