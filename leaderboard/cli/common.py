"""What every command shares: the parser factory, option types, and running a command."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from importlib import metadata
from typing import Any

Command = Callable[[argparse.Namespace], int]
"""A command function: the parsed arguments -> exit status."""


class _Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Help with every option's default (choices show in its metavar or its help); a None
    default is left to the help text to explain."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None:
            return action.help
        return super()._get_help_string(action)


def make_parser(prog: str, description: str) -> tuple[argparse.ArgumentParser, Any]:
    """A program's parser with ``--version`` and its (required) subcommands action."""
    p = argparse.ArgumentParser(prog=prog, description=description, formatter_class=_Formatter)
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    return p, p.add_subparsers(dest="command", required=True, metavar="COMMAND")


def add_command(commands: Any, name: str, func: Command, help: str) -> argparse.ArgumentParser:
    """A subcommand `name` of a `make_parser` parser, running `func`."""
    p = commands.add_parser(name, help=help, description=help, formatter_class=_Formatter)
    p.set_defaults(func=func)
    return p


def _version() -> str:
    try:
        return metadata.version("reach-envs")
    except metadata.PackageNotFoundError:  # running from a source tree that is not installed
        return "(not installed)"


class LazyChoices(Sequence[str]):
    """An option's choices computed on first use, so that building the parser imports nothing.
    Give the option a ``metavar`` (argparse lists the choices of an option without one when it
    is added) and ``%(choices)s`` in its help."""

    def __init__(self, load: Callable[[], Sequence[str]]) -> None:
        self._load = load
        self._items: tuple[str, ...] | None = None

    def _get(self) -> tuple[str, ...]:
        if self._items is None:
            self._items = tuple(self._load())
        return self._items

    def __getitem__(self, index: Any) -> Any:
        return self._get()[index]

    def __len__(self) -> int:
        return len(self._get())


def parse_key_value(text: str) -> tuple[str, Any]:
    """A ``KEY=VALUE`` command-line option: the value as JSON when it parses, else as text."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    k, v = text.split("=", 1)
    try:
        return k, json.loads(v)
    except json.JSONDecodeError:
        return k, v


def positive_int(text: str) -> int:
    """An integer option that must be >= 1."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def run(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Parse `argv` (default: ``sys.argv[1:]``; kept as ``args.argv``) and run the command; a
    `ValueError` is printed as ``<prog> <command>: error: ...`` and exits with status 2."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv
    try:
        return int(args.func(args))
    except ValueError as exc:
        print(f"{parser.prog} {args.command}: error: {exc}", file=sys.stderr)
        return 2
