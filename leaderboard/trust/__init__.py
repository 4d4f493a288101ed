"""Trust: what keeps a submission from harming or fooling the leaderboard.

It owns the jailed child process (`jail`, `jail_procs`, `jail_sweep`, `jailboot`, `isolation`),
the child's side (`child`, `child_policy`), the parent's handle on it and its limits
(`sandbox`, `spec`), the byte protocol between them (`wire`), the one declared view of the data
a child is sent (`public`), the secret of an official run (`seal`), the failure records
(`failures`) and the display names compared on their confusables skeleton (`names`). It imports
the other packages of the project (human_models, reach_envs, baselines) and nothing else of the
leaderboard: the protocol, the execution and the board build on it.
"""
