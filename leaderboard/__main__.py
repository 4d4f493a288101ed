"""``python -m leaderboard`` = the ``reach-leaderboard`` command."""

import sys

from leaderboard.board_cli import main

sys.exit(main())
