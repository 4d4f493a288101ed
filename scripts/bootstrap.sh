#!/usr/bin/env bash
# Create or reuse .venv and install exactly the locked dependency set (requirements.lock: every
# package of pyproject.toml's dependencies and its dev, mocap, ray, minari, zoo, bench and docs
# extras, with hashes), then reach-envs itself in editable mode. torch is installed first, pinned to the CPU
# build this machine carries (torch==2.13.0); any other torch request would pull a multi-GB CUDA
# build. `bash scripts/lock.sh` refreshes the lock after a dependency change.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
py="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$py" -m venv .venv
fi
stamp=".venv/.reach-envs-installed"
want="$(cat pyproject.toml requirements.lock scripts/bootstrap.sh | sha256sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  pip=(.venv/bin/python -m pip --quiet)
  "${pip[@]}" install torch==2.13.0
  # The lock, hash-checked, with nothing resolved beyond it; then the project (no build
  # isolation: its build back end is the locked setuptools).
  "${pip[@]}" install --require-hashes --no-deps -r requirements.lock
  "${pip[@]}" install --no-deps --no-build-isolation -e .
  "${pip[@]}" check
  echo "$want" > "$stamp"
fi
