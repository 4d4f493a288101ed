"""The protocol: what a score means, from the frozen suites to the stored record.

It owns the hashed task definitions (`suites`, `task_protocol`), the task data and its split
(`data`), the offline metrics (`offline`, `reliability`), the tuned commit rule (`tuning`), the
paired episodes in the env (`online`) and their commit score (`commit_score`), pooling seeds
(`scoring`), the typed task blocks (`task_results`), the one place a record is built (`results`),
the results store (`store`), the realism report (`realism`), a recording's twin (`twin`) and PFT's
performance surface (`surface`). It may import `leaderboard.trust` (the seal, the sandbox's
type, failures), never the execution, the board or the CLIs.
"""
