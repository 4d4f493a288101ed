"""Publishing: the board as Markdown and as an HTML page with its figures.

It owns the board's pages (`board`, `board_tables`, the Jinja2 template in `templates/`), its
figures (`plots`, `realism_plot`, `scenes_figure`). It may import `leaderboard.trust`,
`leaderboard.protocol` and `leaderboard.execution` (the rows' order), never the CLIs.
"""
