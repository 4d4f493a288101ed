"""Execution: entries run as cells, on this process, a process pool or Ray.

It owns the rows of the board (`entries`, `policy_entry`), the one interface a cell sees of
an entry of any kind (`handles`: a predictor's cell in `predictor_cell`, a trained RL run's in
`policy_sandbox`), a run as cells with their content keys and signed cache (`cells`), the
executors (`executors`) and the run of a whole suite (`runner`). It may import
`leaderboard.trust` and `leaderboard.protocol`, never the board or the CLIs.
"""
