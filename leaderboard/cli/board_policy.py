"""Scoring and storing a trained RL run on a suite (``reach-leaderboard submit-policy``)."""

from __future__ import annotations

import dataclasses
import json
import shlex
import sys
from pathlib import Path
from typing import Any


def score_policy(
    entry: Any,
    suite: Any,
    *,
    command: str = "",
    seal: Any = None,
    progress: bool = True,
    workers: int = 1,
    online: bool = True,
) -> dict[str, Any]:
    """The record of policy `entry` (`leaderboard.execution.policy_entry.policy_entry`) on `suite`:
    every
    task, the ones that do not apply skipped."""
    from leaderboard.execution.runner import run_suite

    records = run_suite(
        [entry],
        suite,
        command=command,
        progress=progress,
        seal=seal,
        workers=workers,
        online=online,
    )
    return records[0]


def submit_policy(
    run_dir: str | Path,
    suite: Any,
    *,
    name: str | None = None,
    results_dir: Path | None = None,
    md_path: Path | None = None,
    html_path: Path | None = None,
    command: str = "",
    seal: Any = None,
    workers: int = 1,
    online: bool = True,
) -> int:
    """Score the run folder on `suite` and store the record when no task failed and at least
    one applied; returns the exit status (0 stored, 1 failed or nothing applied).

    Raises:
        RunFolderError: the run folder is malformed (nothing is run).
        ValueError: `name` is a built-in's, or the store holds it for another factory.
    """
    from leaderboard.execution.entries import check_submission_name
    from leaderboard.execution.policy_entry import policy_entry
    from leaderboard.protocol.store import load_results, save_result

    entry = policy_entry(run_dir, name)
    clean = check_submission_name(entry.name, entry.spec.target, load_results(results_dir)[0])
    entry = dataclasses.replace(entry, name=clean)
    cmd = command or f"reach-leaderboard submit-policy {shlex.quote(str(run_dir))}"
    rec = score_policy(entry, suite, command=cmd, seal=seal, workers=workers, online=online)
    blocks = rec["tasks"].values()
    if rec["failures"] or not any(b["status"] == "ok" for b in blocks):
        why = {n: b.get("message") for n, b in rec["tasks"].items() if b["status"] != "ok"}
        report = {"submission": entry.name, "status": rec["status"], "failures": rec["failures"]}
        print(json.dumps({**report, "not_scored": why}, indent=1))
        print(
            "policy not stored: a result is stored when no task failed and at least one "
            "applies (see above)",
            file=sys.stderr,
        )
        return 1
    print(f"wrote {save_result(rec, results_dir)}")
    _print_policy_scores(rec)
    from leaderboard.publish.board import render

    try:
        md, ht, _ = render(results_dir, md_path, html_path)
        print(f"board: {md}, {ht}")
    except Exception as exc:  # the record is stored; `render` re-renders the board later
        print(
            f"warning: the board was not re-rendered ({exc!r}); the record is stored",
            file=sys.stderr,
        )
    return 0


def _print_policy_scores(rec: dict[str, Any]) -> None:
    """One line per task of a policy's record: its status and commit score with its CI."""
    for n, b in rec["tasks"].items():
        score = (b.get("online") or {}).get("score", {})
        if score:
            lo, hi = score["ci"]
            print(f"  {n}: {b['status']}, commit score {score['mean']:.1f} [{lo:.1f}, {hi:.1f}]")
        else:
            print(f"  {n}: {b['status']} ({b.get('message')})")
