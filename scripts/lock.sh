#!/usr/bin/env bash
# Refresh requirements.lock: every package (with its SHA-256 hashes) that pyproject.toml's
# dependencies and its dev, mocap, ray, minari, zoo, bench and docs extras resolve to here, plus
# the pins of requirements.in (torch's CPU build, pip, setuptools, wheel). pip-tools runs in a venv
# of its own (.venv-lock), so the lock does not depend on what the project's .venv holds.
# Run it after changing a dependency in pyproject.toml and commit the new lock with that change.
# The lock's pins are kept where they still fit; extra arguments go to pip-compile, e.g.
# `--upgrade-package NAME` to move one pin (or one a new dependency conflicts with), `--upgrade`
# to resolve every pin anew.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
py="${PYTHON:-python3}"
if [ ! -x .venv-lock/bin/pip-compile ]; then
  "$py" -m venv .venv-lock
  .venv-lock/bin/python -m pip install --quiet pip==26.3.1 pip-tools==7.6.2
fi
.venv-lock/bin/pip-compile --quiet --generate-hashes --allow-unsafe --strip-extras \
  --extra dev --extra mocap --extra ray --extra minari --extra zoo --extra bench --extra docs \
  --no-emit-index-url --no-emit-find-links --no-header \
  --output-file requirements.lock "$@" pyproject.toml requirements.in
echo "wrote requirements.lock ($(grep -c '==' requirements.lock) pins)"
