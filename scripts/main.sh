#!/usr/bin/env bash
# Set up (or reuse) .venv, then run the main job. Extra arguments go to the command.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/bootstrap.sh"
cd "$here"
exec .venv/bin/reach-envs main "$@"
