#!/usr/bin/env bash
# Create or reuse .venv and install reach-envs with its dev, mocap, ray, minari and docs extras.
# torch is installed first, pinned to the CPU build this machine carries (torch==2.13.0);
# any other torch request would pull a multi-GB CUDA build.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
py="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$py" -m venv .venv
fi
stamp=".venv/.reach-envs-installed"
want="$(cat pyproject.toml scripts/bootstrap.sh | sha256sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet torch==2.13.0
  .venv/bin/python -m pip install --quiet -e ".[dev,mocap,ray,minari,docs]"
  echo "$want" > "$stamp"
fi
