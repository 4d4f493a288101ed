"""``python -m leaderboard`` = the ``reach-leaderboard`` command."""

import sys

from leaderboard.cli.board import main

sys.exit(main())
