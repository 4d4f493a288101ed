"""The ``reach-leaderboard`` command (also ``python -m leaderboard``).

::

    reach-leaderboard run --suite quick [--predictors pft gmm ...] [--workers N] [--data PATH]
    reach-leaderboard run --suite standard --backend ray --address auto   # on a Ray cluster
    reach-leaderboard submit mypkg.mymodule:make_predictor --name "My predictor" --suite standard
    REACH_LEADERBOARD_SECRET=... reach-leaderboard submit ...   # official: hidden test sets
    reach-leaderboard submit-policy runs/handover --name "PPO handover" --suite standard
    reach-leaderboard render
    reach-leaderboard validate mypkg.mymodule:make_predictor
    reach-leaderboard sign results/quick-pft-0123456789abcdef.json ...

``run`` scores built-in predictors (default: every registered baseline plus the ``random`` and
``oracle`` reference rows), stores one result per predictor and renders the board; ``submit``
scores one factory (stopping at its first failure) and prints the stored board of its suite
with the rank the submission has there; ``submit-policy`` scores a trained
``reach-envs train`` run, whose policy commits, on the tasks of its scene; ``validate`` checks
the contract in a sandbox on a few reaches without scoring; ``sign`` signs stored results with this
leaderboard's key (records stored before signing existed). With a secret
(``$REACH_LEADERBOARD_SECRET`` or ``--secret-file``) ``run`` and ``submit`` score on hidden test
sets derived from it (the results say ``sealed``); without one, on the public seeds. Exit
status: 0 on success, 1 when a submission or a predictor failed (the failure record is printed),
2 for bad arguments.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from leaderboard.cli import names
from leaderboard.cli.common import (
    LAYOUT_CHOICES,
    PREDICTOR_CHOICES,
    add_command,
    check_output,
    make_parser,
    positive_int,
    run,
)


def _add_store_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--results", type=Path, default=None, help="results folder (default: the store's)"
    )
    p.add_argument(
        "--md", type=Path, default=None, help="LEADERBOARD.md path (default: the board's)"
    )
    p.add_argument("--html", type=Path, default=None, help="index.html path (default: the board's)")


def _add_suite_args(p: argparse.ArgumentParser, default: str) -> None:
    """The suite, the tasks run in parallel, an extra recorded dataset and the online switch."""
    p.add_argument(
        "--suite", choices=names.SUITES, default=default, metavar="SUITE", help="suite name"
    )
    p.add_argument("--workers", type=positive_int, default=1, help="tasks scored in parallel")
    p.add_argument("--data", type=Path, default=None, help="add a recorded dataset as a task")
    p.add_argument(
        "--data-layout",
        default=None,
        choices=LAYOUT_CHOICES,
        metavar="LAYOUT",
        help="layout of --data (default: fitted to the data)",
    )
    p.set_defaults(flags={"layout": "--data-layout LAYOUT"})  # what errors call `layout=`
    p.add_argument("--no-online", action="store_true", help="skip the env rollouts")
    p.add_argument(
        "--tasks",
        nargs="+",
        default=None,
        metavar="TASK",
        help="only these tasks of the suite (a derived suite version)",
    )
    p.add_argument(
        "--secret-file",
        type=Path,
        default=None,
        help="official run: hidden test sets from this file's secret (else "
        "$REACH_LEADERBOARD_SECRET; neither: public seeds)",
    )
    p.add_argument(
        "--allow-weak-isolation",
        action="store_true",
        help="official run on a machine whose jail lacks some isolation (the records and the "
        "board name what is missing)",
    )


def _add_backend_args(p: argparse.ArgumentParser) -> None:
    """Where the cells run (`leaderboard.execution.executors`) and the cell cache
    (`leaderboard.execution.cells`)."""
    p.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local process pool (--workers), or Ray tasks (the reach-envs[ray] "
        "extra; a new local instance with --workers CPUs, or --address)",
    )
    p.add_argument(
        "--address", default=None, help="Ray cluster: 'auto', host:port (default $RAY_ADDRESS)"
    )
    p.add_argument(
        "--cells",
        type=Path,
        default=None,
        help="cell cache folder (default: the leaderboard home's cells/)",
    )
    p.add_argument(
        "--no-cache",
        action="store_true",
        help="neither read nor write the cell cache (every cell runs)",
    )


def build_parser() -> argparse.ArgumentParser:
    """The ``reach-leaderboard`` parser (imports none of the commands' modules)."""
    p, commands = make_parser("reach-leaderboard", __doc__.split("::")[0])
    r = add_command(commands, "run", _cmd_run, "score built-in predictors on a suite")
    _add_suite_args(r, "quick")
    r.add_argument(
        "--predictors",
        nargs="+",
        default=None,
        choices=PREDICTOR_CHOICES,
        metavar="NAME",
        help="registered predictors (default: leaderboard.execution.entries.BUILTIN_PREDICTORS)",
    )
    r.add_argument("--no-store", action="store_true", help="do not write results")
    _add_store_args(r)
    _add_backend_args(r)

    s = add_command(commands, "submit", _cmd_submit, "score one predictor factory on a suite")
    s.add_argument("factory", help="package.module:factory or path/to/file.py:factory")
    s.add_argument("--name", required=True, help="display name on the board")
    _add_suite_args(s, "standard")
    _add_store_args(s)

    sp = add_command(
        commands,
        "submit-policy",
        _cmd_submit_policy,
        "score a trained RL run (`reach-envs train`) on a suite",
    )
    sp.add_argument("run_dir", type=Path, help="a run folder written by `reach-envs train`")
    sp.add_argument("--name", default=None, help="display name (default: ALGO-FOLDER)")
    _add_suite_args(sp, "standard")
    _add_store_args(sp)

    d = add_command(
        commands,
        "render",
        _cmd_render,
        "write LEADERBOARD.md, index.html and its plots/ from the results",
    )
    d.add_argument("--no-plots", action="store_true", help="tables only, no figures")
    _add_store_args(d)

    g = add_command(
        commands, "sign", _cmd_sign, "sign the named result files with this leaderboard's key"
    )
    g.add_argument("files", nargs="+", type=Path, help="result files (their names are checked)")

    v = add_command(
        commands, "validate", _cmd_validate, "fast contract check of a factory (no scoring)"
    )
    v.add_argument("factory", help="package.module:factory or path/to/file.py:factory")
    v.add_argument(
        "--layout",
        default="sort_bins",
        choices=LAYOUT_CHOICES,
        metavar="LAYOUT",
        help="layout of the check's reaches",
    )
    v.add_argument("--timeout", type=float, default=120.0, help="wall-clock limit, seconds")
    return p


def _suite(args: argparse.Namespace) -> Any:
    """The suite of the arguments: ``--tasks`` picks tasks, ``--data`` adds a recorded task,
    whose file is read and checked here, before any task runs (as are the public datasets of
    the suite: an unfetched one ends the command with the fetch command)."""
    from leaderboard.protocol.data import check_suite_data, load_task_file
    from leaderboard.protocol.suites import get_suite, recorded_task

    suite = get_suite(args.suite)
    names = getattr(args, "tasks", None)
    if names:
        picked = tuple(suite.task(n) for n in dict.fromkeys(names))
        suite = suite.with_tasks(picked, "tasks=" + ",".join(t.name for t in picked))
    if getattr(args, "data", None) is not None:
        if not args.data.is_file():
            raise ValueError(f"--data {str(args.data)!r}: no such file")
        task = recorded_task(str(args.data), layout=args.data_layout)
        load_task_file(task)  # a RecordedDataError (a ValueError) ends the command here
        suite = suite.with_tasks((*suite.tasks, task), "data")
    check_suite_data(suite)
    return suite


def _seal(args: argparse.Namespace) -> Any:
    """The run's `Seal` (None: public seeds); a sealed run is refused on a machine whose jail
    lacks some isolation unless ``--allow-weak-isolation``."""
    from leaderboard.trust.isolation import check_official_isolation
    from leaderboard.trust.seal import load_seal

    seal = load_seal(getattr(args, "secret_file", None))
    if seal is not None:  # an official run starts only with the whole jail (or told so)
        check_official_isolation(bool(getattr(args, "allow_weak_isolation", False)))
    return seal


def _print_table(results: list[dict[str, Any]]) -> None:
    from leaderboard.publish.board import group_results, md_table, tables

    for key, recs in group_results(results).items():
        print(f"\nSuite {key[0]} v{key[1]} (hash {key[2]})")
        for _title, header, rows in tables(recs)[:1]:
            print(md_table(header, rows))


def _print_rank(results: list[dict[str, Any]], results_dir: Path | None) -> None:
    """Each stored result's board: the overall table of the stored records of its suite, and
    the rank the result has there."""
    from leaderboard.protocol.store import load_results
    from leaderboard.publish.board import board_rank, md_table

    stored, _ = load_results(results_dir)
    for rec in results:
        (_title, header, rows), rank = board_rank(stored, rec)
        s = rec["suite"]
        n = sum(r[0] not in ("ref", "–") for r in rows)
        print(f"\nSuite {s['name']} v{s['version']} (hash {s['hash']}): the stored board")
        print(md_table(header, rows))
        where = f"ranks {rank} of {n}" if rank != "–" else f"is unranked (incomplete) beside {n}"
        print(f"\n{rec['name']} {where} on suite {s['name']} v{s['version']}")


def _report_failures(results: list[dict[str, Any]]) -> int:
    bad = 0
    for rec in results:
        for f in rec.get("failures", []):
            bad += 1
            print(
                f"FAILED {rec['name']} on {f['task']}: [{f['cause']}] {f['detail']}\n"
                f"  fix: {f['fix']}",
                file=sys.stderr,
            )
    return bad


def _store_and_render(results: list[dict], args: argparse.Namespace) -> list[Path]:
    from leaderboard import render, save_result

    paths = [save_result(r, args.results) for r in results]
    md, ht, skipped = render(args.results, args.md, args.html)
    print(f"wrote {len(paths)} result(s); board: {md}, {ht}")
    for s in skipped:
        print(f"warning: {s}", file=sys.stderr)
    return paths


def _cmd_run(args: argparse.Namespace) -> int:
    from leaderboard import builtin_entries, pft_surface, run_suite

    suite = _suite(args)
    seal = _seal(args)
    entries = builtin_entries(args.predictors)
    cmd = "reach-leaderboard " + " ".join(shlex.quote(a) for a in args.argv)
    t0 = time.monotonic()
    from leaderboard.execution.cells import CellCache

    cache = None if args.no_cache else CellCache(args.cells)
    results = run_suite(
        entries,
        suite,
        workers=args.workers,
        online=not args.no_online,
        command=cmd,
        seal=seal,
        backend=args.backend,
        address=args.address,
        cache=cache,
    )
    if cache is not None:
        print(
            f"cells: {len(cache.hits)} from the cache, {len(cache.writes)} computed and "
            f"stored in {cache.folder}",
            file=sys.stderr,
        )
    for rec in results:
        if rec["name"] == "pft" and rec["status"] != "failed":
            try:
                rec.setdefault("extras", {})["performance_surface"] = pft_surface(suite)
            except Exception as exc:  # the surface is an extra; the scores stand without it
                print(f"warning: PFT performance surface failed: {exc!r}", file=sys.stderr)
    wall = time.monotonic() - t0
    for rec in results:
        rec["suite_wall_s"] = round(wall, 1)
    bad = _report_failures(results)
    keep = [r for r in results if r["status"] != "failed"]
    if not args.no_store and keep:
        _store_and_render(keep, args)
    _print_table(results)
    print(
        f"\n{suite.name} suite: {len(entries)} predictor(s) × {len(suite.tasks)} task(s) in "
        f"{wall:.0f} s"
    )
    return 1 if bad else 0


def submit(
    factory: str,
    name: str,
    suite: Any,
    *,
    results_dir: Path | None = None,
    md_path: Path | None = None,
    html_path: Path | None = None,
    workers: int = 1,
    online: bool = True,
    command: str = "",
    progress: bool = True,
    seal: Any = None,
) -> int:
    """Score `factory` on `suite` (a `Suite` or its name; hidden test sets with `seal`); store
    and render only when every task succeeded. Returns the exit status (0 stored, 1 failed: the
    failure record is printed and the store is not touched).

    Raises:
        ValueError: `name` is a built-in's, or the store holds it for another factory.
    """
    from leaderboard import Entry, FactorySpec, get_suite, load_results
    from leaderboard.execution.entries import check_submission_name
    from leaderboard.execution.runner import run_suite

    name = check_submission_name(name, factory, load_results(results_dir)[0])
    entry = Entry(name, FactorySpec(factory), "submission")
    results = run_suite(
        [entry],
        get_suite(suite),
        workers=workers,
        online=online,
        command=command or f"reach-leaderboard submit {factory} --name {shlex.quote(name)}",
        fail_fast=True,
        progress=progress,
        seal=seal,
    )
    rec = results[0]
    if rec["status"] != "ok":
        _report_failures(results)
        print(
            json.dumps(
                {"submission": name, "status": rec["status"], "failures": rec["failures"]}, indent=1
            )
        )
        print("submission not stored: fix the failure above and submit again", file=sys.stderr)
        return 1
    ns = argparse.Namespace(results=results_dir, md=md_path, html=html_path)
    _store_and_render(results, ns)
    _print_rank(results, results_dir)
    return 0


def _cmd_submit(args: argparse.Namespace) -> int:
    return submit(
        args.factory,
        args.name,
        _suite(args),
        results_dir=args.results,
        md_path=args.md,
        html_path=args.html,
        workers=args.workers,
        online=not args.no_online,
        command="reach-leaderboard " + " ".join(shlex.quote(a) for a in args.argv),
        seal=_seal(args),
    )


def _cmd_submit_policy(args: argparse.Namespace) -> int:
    from leaderboard.cli.board_policy import submit_policy

    return submit_policy(
        args.run_dir,
        _suite(args),
        name=args.name,
        results_dir=args.results,
        md_path=args.md,
        html_path=args.html,
        workers=args.workers,
        online=not args.no_online,
        command="reach-leaderboard " + " ".join(shlex.quote(a) for a in args.argv),
        seal=_seal(args),
    )


def _cmd_render(args: argparse.Namespace) -> int:
    from leaderboard import render

    if args.results is not None and not args.results.is_dir():
        raise ValueError(f"--results {str(args.results)!r}: no such results folder")
    check_output(args.md, "--md")
    check_output(args.html, "--html")
    md, ht, skipped = render(args.results, args.md, args.html, plots=not args.no_plots)
    for s in skipped:
        print(f"warning: {s}", file=sys.stderr)
    figures = "" if args.no_plots else f" (figures in {ht.parent / 'plots'})"
    print(f"wrote {md} and {ht}{figures}")
    return 0


def _cmd_sign(args: argparse.Namespace) -> int:
    """Sign each named result file (`leaderboard.protocol.store.sign_file`)."""
    from leaderboard.protocol.store import key_path, sign_file

    for path in args.files:
        rec = sign_file(path)
        print(f"signed {path} ({rec['name']}, created {rec.get('created_utc')})")
    print(f"key: {key_path()}")
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    from leaderboard import FactorySpec, SubmissionFailure, validate_factory

    try:
        report = validate_factory(FactorySpec(args.factory), args.layout, timeout_s=args.timeout)
    except SubmissionFailure as f:
        print(f"INVALID {args.factory}: {f.message}", file=sys.stderr)
        return 1
    print(json.dumps(report, indent=1))
    print(f"OK: {args.factory} follows the predictor contract")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``reach-leaderboard`` with `argv` (default: the command line); returns the exit
    status."""
    return run(build_parser(), argv)
