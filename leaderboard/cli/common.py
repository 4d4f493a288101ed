"""What every command shares: the parser factory, option types, and running a command."""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from leaderboard.cli import names

Command = Callable[[argparse.Namespace], int]
"""A command function: the parsed arguments -> exit status."""


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Help that ends every option with its choices and its default: ``(one of a, b; default:
    a)``. Choices are listed when a metavar hides them (a `LazyChoices` needs one) and the help
    does not; the default is left out when the help already says it, when there is none (None,
    an empty list) and for a flag (``store_true``: off unless given)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        help = action.help or ""
        notes = []
        if action.choices is not None and action.metavar is not None and "%(choices)" not in help:
            notes.append("one of %(choices)s")
        if _shows_default(action, help):
            notes.append("default: " + _default_text(action.default).replace("%", "%%"))
        if not notes:
            return help
        at = help.rfind("(default")
        if at >= 0 and help.endswith(")"):  # the help's own "(default: ...)" takes the notes
            return f"{help[: at + 1]}{'; '.join(notes)}; {help[at + 1 :]}"
        return f"{help} ({'; '.join(notes)})"


def _shows_default(action: argparse.Action, help: str) -> bool:
    default = action.default
    if default is None or default is argparse.SUPPRESS or "%(default)" in help:
        return False
    if "(default" in help or (isinstance(default, list | tuple) and not default):
        return False
    if action.nargs == 0 and isinstance(default, bool) and action.const is (not default):
        return False  # a flag (store_true, store_false): off unless given
    return bool(action.option_strings) or action.nargs in (argparse.OPTIONAL, "*")


def _default_text(default: Any) -> str:
    if isinstance(default, list | tuple):
        return " ".join(map(str, default))
    return str(default)


def make_parser(prog: str, description: str) -> tuple[argparse.ArgumentParser, Any]:
    """A program's parser with ``--version`` and its (required) subcommands action."""
    p = argparse.ArgumentParser(prog=prog, description=description, formatter_class=HelpFormatter)
    p.add_argument("--version", action=_Version, help="print the version and exit")
    return p, p.add_subparsers(dest="command", required=True, metavar="COMMAND")


def add_command(commands: Any, name: str, func: Command, help: str) -> argparse.ArgumentParser:
    """A subcommand `name` of a `make_parser` parser, running `func`."""
    p = commands.add_parser(name, help=help, description=help, formatter_class=HelpFormatter)
    p.set_defaults(func=func)
    return p


class _Version(argparse.Action):
    """``--version``: prints ``<prog> <version>`` and exits; the version (`human_models.version`)
    is read only when asked, so that building the parser reads no metadata."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, *_: Any) -> None:
        print(f"{parser.prog} {_version()}")  # on stdout, as argparse's own version action
        parser.exit()


def _version() -> str:
    """`human_models.version.distribution_version()`, run from its file when `human_models` is
    not imported yet (importing the package would load numpy and scipy: ~1 s for a version)."""
    if "human_models" in sys.modules:
        from human_models.version import distribution_version

        return distribution_version()
    spec = importlib.util.find_spec("human_models")  # a top-level name: imports nothing
    if spec is None or spec.origin is None:
        raise RuntimeError("the human_models package is not installed: pip install reach-envs")
    path = Path(spec.origin).with_name("version.py")
    module_spec = importlib.util.spec_from_file_location("_reach_envs_version", path)
    if module_spec is None or module_spec.loader is None:
        raise RuntimeError(f"cannot load {path}: reinstall reach-envs")
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    return module.distribution_version()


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


LAYOUT_CHOICES = names.LAYOUTS
"""The layout names (`human_models.LAYOUT_NAMES`), as option choices."""
SENSOR_CHOICES = names.SENSORS
"""The sensor presets (`human_models.SENSOR_NAMES`), as option choices."""
PREDICTOR_CHOICES = names.PREDICTORS
"""The registered predictors (`baselines.available()`), as option choices."""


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


#: What a command raises for a mistake in its input (the project's errors are `ValueError`s:
#: `RecordedDataError`, `DatasetError`, `CheckpointError`, `RunFolderError`, ...; a missing or
#: unwritable file is an `OSError` of these kinds).
USER_ERRORS: tuple[type[BaseException], ...] = (
    ValueError,
    FileNotFoundError,
    FileExistsError,
    IsADirectoryError,
    NotADirectoryError,
    PermissionError,
)


def error_message(exc: BaseException, flags: Mapping[str, str] | None = None) -> str:
    """The message of a user error `exc`; a library keyword ``name=`` it names is given as the
    command's option (`flags`: keyword -> option, e.g. ``{"layout": "--data-layout LAYOUT"}``)."""
    if isinstance(exc, FileExistsError | NotADirectoryError) and exc.filename is not None:
        text = f"{exc.filename}: a file is in the way of a folder there; give another path"
    elif isinstance(exc, OSError) and exc.filename is not None:
        text = f"{exc.filename}: {exc.strerror or exc}"
    else:
        text = str(exc) or type(exc).__name__
    for keyword, flag in (flags or {}).items():
        text = re.sub(rf"(?<![\w-]){re.escape(keyword)}=(?=\W|$)", flag, text)
    return text


def check_output(path: Path | None, flag: str) -> None:
    """`ValueError` when the output `path` of option `flag` cannot be written because a file is
    where one of its folders would be (checked before any work, so nothing is half-written)."""
    if path is None:
        return
    for folder in Path(path).parents:
        if folder.exists():
            if not folder.is_dir():
                raise ValueError(f"{flag} {str(path)!r}: {folder} is a file, not a folder")
            return


def run(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Parse `argv` (default: ``sys.argv[1:]``; kept as ``args.argv``) and run the command. The
    one place a command's error becomes a message: a `USER_ERRORS` exception is printed as
    ``<prog> <command>: error: ...`` (library keywords named as the command's options:
    ``args.flags``) and exits with status 2; Ctrl-C exits with status 130."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv
    try:
        return int(args.func(args))
    except USER_ERRORS as exc:
        message = error_message(exc, getattr(args, "flags", None))
        print(f"{parser.prog} {args.command}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{parser.prog} {args.command}: interrupted", file=sys.stderr)
        return 130
