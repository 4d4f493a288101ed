"""The command-line programs: ``reach-envs`` (`envs`; its ``train`` and ``evaluate`` commands are
in `rl`) and ``reach-leaderboard`` (`board`, also ``python -m leaderboard``). They live in
`leaderboard` because it is the one package allowed to import all the others
(docs/ARCHITECTURE.md). Building a parser imports nothing heavy: each command imports what it
needs when it runs, so ``--help`` is fast.
"""
