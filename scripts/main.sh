#!/usr/bin/env bash
# Set up (or reuse) .venv, then run the main job: the quick leaderboard of every built-in
# baseline (progress bar, then the table; results in ./reach-leaderboard, board rendered).
# Extra arguments go to `reach-leaderboard run`.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/bootstrap.sh"
cd "$here"
exec .venv/bin/reach-leaderboard run --suite quick --workers 2 "$@"
