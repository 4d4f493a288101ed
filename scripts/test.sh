#!/usr/bin/env bash
# Set up (or reuse) .venv, then run ruff, mypy (pyproject.toml's [tool.mypy]) and the whole test
# suite, one pytest worker per core (pytest-xdist; `-n 0` runs it in one process). Extra arguments
# go to pytest.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/bootstrap.sh"
cd "$here"
.venv/bin/python -m ruff check .
.venv/bin/python -m ruff format --check .
.venv/bin/python -m mypy
exec .venv/bin/python -m pytest -q -n auto "$@"
