"""``python -m reach_envs.hyperparams ALGO``: print the path of ALGO's Zoo hyperparameter file."""

from __future__ import annotations

import sys

from reach_envs.hyperparams import ZOO_ALGOS, hyperparams_path


def main(argv: list[str] | None = None) -> int:
    """Print the file of the one algorithm named in `argv` (default: the command line)."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or args[0] not in ZOO_ALGOS:
        print(f"usage: python -m reach_envs.hyperparams {{{','.join(ZOO_ALGOS)}}}", file=sys.stderr)
        return 2
    print(hyperparams_path(args[0]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
