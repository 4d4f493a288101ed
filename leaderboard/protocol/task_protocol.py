"""A task's protocol: the split of its dataset (`SplitSpec`), its online episodes (`OnlineSpec`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

SplitName = Literal["random", "subject", "target", "target+random"]
SPLITS: tuple[str, ...] = get_args(SplitName)


@dataclass(frozen=True)
class SplitSpec:
    """How a task's dataset is split (`leaderboard.protocol.data.split_task`; the split seed is the
    task seed): people held out whole, people held out for tuning, then the split of the rest.

    Attributes:
        kind: the split of the seen people's reaches: ``random`` (PFT's sub-sampling per
            motion class), ``subject``, ``target`` (HINT's held-out targets) or
            ``target+random``: held-out targets (``test_fraction`` of them) plus, of every seen
            target, all but ``n_train_per_class`` reaches also in the test split (so the test
            has seen and unseen targets, as in HINT Sec. 4).
        n_train_per_class: training reaches per motion class (``random``, ``target+random``).
        test_fraction: fraction of reaches (``random`` without ``n_train_per_class``), subjects
            or targets held out.
        unseen_people: fraction of the people held out whole: their reaches are the primary
            test set (new people), the seen people's test reaches a second column; 0 = no
            people held out (every test reach counts).
        validation: fraction held out of the training part to tune the commit rule, never
            fitted on: whole people when people are held out (and two or more remain), else
            that fraction of each motion class's training reaches.
    """

    kind: SplitName = "random"
    n_train_per_class: int | None = None
    test_fraction: float = 0.5
    unseen_people: float = 0.0
    validation: float = 0.25

    def __post_init__(self) -> None:
        if self.kind not in SPLITS:
            raise ValueError(f"unknown split kind {self.kind!r}; expected one of {SPLITS}")
        if self.kind == "target+random" and self.n_train_per_class is None:
            raise ValueError("a 'target+random' split needs n_train_per_class")
        if not 0.0 <= self.unseen_people < 1.0:
            raise ValueError(f"unseen_people must be in [0, 1), got {self.unseen_people}")
        if not 0.0 < self.validation < 1.0:
            raise ValueError(f"validation must be in (0, 1), got {self.validation}")


@dataclass(frozen=True)
class OnlineSpec:
    """The online protocol in the envs (`leaderboard.protocol.online`,
    `leaderboard.protocol.tuning`).

    Attributes:
        n_episodes: paired test episodes of the task in all (spread evenly over its seeds; the
            same reaches, env seeds and sensor noise for every predictor); 0 = offline only.
        confirm_candidates: the best rules of the offline replay on the validation reaches that
            are run in the env to pick the tuned rule.
        confirm_episodes: validation episodes per candidate (per seed).
    """

    n_episodes: int = 50
    confirm_candidates: int = 3
    confirm_episodes: int = 24

    def __post_init__(self) -> None:
        if self.n_episodes < 0:
            raise ValueError(f"n_episodes must be >= 0, got {self.n_episodes}")
        if self.confirm_candidates < 1 or self.confirm_episodes < 1:
            raise ValueError("confirm_candidates and confirm_episodes must be >= 1")
