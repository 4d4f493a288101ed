"""Frozen leaderboard suites: the tasks, their data and their protocol, as data.

A `Suite` is a version and a tuple of `Task`s. Every result records the suite's name, version and
content hash (`Suite.content_hash`, SHA-256 of its canonical JSON), so scores of different suite
versions are never put in one table. Change anything in a suite → bump its version.

Each `Task` fixes the layout, the synthesis seeds (one dataset and one split per seed),
reaches per motion class, subjects, the sensor preset, the split (people held out, validation,
split kind), the task-level prior, the per-task time budget and memory limit of a submission,
the online protocol (paired test episodes, the tuning's confirmation) and per-predictor options
of the built-in baselines.

Primary score (one per task, `leaderboard.protocol.commit_score`): the **commit score** — the mean
env return of the predictor's commit rule (tuned per seed on validation reaches,
`leaderboard.protocol.tuning`) on paired test episodes, normalised so that never committing scores 0
and the oracle 100. The overall score is the mean of the task scores; predictors are ranked by it.
Early accuracy (`PRIMARY_SCORE`: the mean of the tie-aware accuracy at 20, 40, 60 and 80 % of the
reach by time, PFT's M4 fractions, Pérez-D'Arpino & Shah 2015, Sec. V-D; random scores 100/K) stays
as a column. Every task holds a third of its people out whole: the primary protocol scores those new
people; the seen people's test reaches are a second column. The quick and standard tasks
synthesize people of the population fitted to the public recordings (``recorded``) on a copy of
their scene drawn from each seed (`human_models.layouts.draw`; hidden with the seeds on an
official run), so no predictor is tested on a layout it was trained on.

- ``quick`` — all six scenes, small enough to score every built-in baseline on a laptop (timings
  in ``docs/results_leaderboard.md``); the learned baselines use their ``"tiny"`` preset
  (recorded in the result).
- ``standard`` — the papers' protocols: PFT's 1-axis and 2-axes tasks with 10 training reaches per
  class and repeated random sub-sampling, PFT's task-prior sequences, HINT's 176-target grid with
  held-out targets, MEDIRL's handover with MediaPipe-like tracking, FST-Trans's assembly.
- ``recorded`` — one task per public dataset of `human_models.datasets` (``kinect_intent``,
  ``roag``), offline: new people held out whole and the seen people's own held-out reaches beside
  them; runnable once the user has fetched the files.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from typing import Any, Literal, get_args

from human_models.fileio import file_sha256
from human_models.layouts import LAYOUT_NAMES
from human_models.names import lookup
from human_models.sensors import SENSOR_NAMES
from leaderboard.protocol.task_protocol import OnlineSpec, SplitSpec

PRIMARY_SCORE = "early_accuracy"
PRIMARY_DOC = (
    "early accuracy: mean tie-aware accuracy at 20/40/60/80 % of the reach by time, in % "
    "(PFT's M4 fractions); chance = 100/K"
)
SUITE_NAMES: tuple[str, ...] = ("quick", "standard", "recorded")

PriorName = Literal["none", "sequence"]
PRIORS: tuple[str, ...] = get_args(PriorName)
ConfigName = Literal["tiny", "default"]
CONFIGS: tuple[str, ...] = get_args(ConfigName)


#: thresholds of the offline accuracy–decision-time front (from the streamed beliefs)
FRONT_THRESHOLDS: tuple[float, ...] = (0.0, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99)


#: fields added after suites were published, left out of `Task.to_dict` while unset
_UNSET_FIELDS: dict[str, Any] = {"data_sha256": None, "population": None, "draw_layouts": False}


@dataclass(frozen=True)
class Task:
    """One task of a suite (see the module docstring).

    Attributes:
        name: task id (unique in the suite).
        layout: layout name (`human_models.LAYOUT_NAMES`).
        sensor: sensor preset applied to the synthesized reaches.
        seeds: synthesis + split seeds; CIs bootstrap over reaches and seeds.
        n_per_class: reaches per motion class synthesized per seed.
        subjects: synthetic subjects per seed.
        split: train/test split.
        prior: ``sequence``: each test reach gets the task-level prior of its sequence
            (`TaskPrior` fitted on the training sequences, PFT Eq. 5), else none.
        time_budget_s: wall-clock limit of one predictor on this task (build, fit, scoring).
        memory_mb: memory limit of the predictor's process (MiB).
        config: ``tiny``: built-in baselines use their ``"tiny"`` preset; ``default``: their
            defaults.
        predictor_options: built-in name → extra options for this task (e.g. PFT's
            ``small_classes='pool'`` where classes have a single reach).
        online: the online protocol.
        data: path of a recorded dataset (`load_recorded`) used instead of synthesis.
        data_sha256: SHA-256 (hex) of the file at `data`, checked before it is loaded (part of
            the task and so of the suite hash; written only when set).
        max_test: at most this many test reaches of new people, of seen people and validation
            reaches per seed (seeded subsamples), or None.
        description: one line for the board.
        population: the synthesized people (`human_models.population.POPULATIONS`), or None
            for the default `Population` (written only when set).
        draw_layouts: each seed synthesizes on its own copy of `layout` drawn from the seed's
            synthesis seed (`human_models.layouts.draw`), hidden with the seeds on an official
            run, so no predictor was trained on the layout it is tested on (written only when
            set).
    """

    name: str
    layout: str
    sensor: str
    seeds: tuple[int, ...]
    n_per_class: int
    subjects: int = 4
    split: SplitSpec = field(default_factory=SplitSpec)
    prior: PriorName = "none"
    time_budget_s: float = 300.0
    memory_mb: int = 3072
    config: ConfigName = "tiny"
    predictor_options: dict[str, dict[str, Any]] = field(default_factory=dict)
    online: OnlineSpec = field(default_factory=OnlineSpec)
    data: str | None = None
    max_test: int | None = None
    description: str = ""
    data_sha256: str | None = None
    population: str | None = None
    draw_layouts: bool = False

    def __post_init__(self) -> None:
        if self.data is None and self.layout not in LAYOUT_NAMES:
            raise ValueError(f"unknown layout {self.layout!r}; expected one of {LAYOUT_NAMES}")
        if self.sensor not in SENSOR_NAMES:
            raise ValueError(f"unknown sensor {self.sensor!r}; expected one of {SENSOR_NAMES}")
        if self.prior not in PRIORS:
            raise ValueError(f"unknown prior {self.prior!r}; expected one of {PRIORS}")
        if self.config not in CONFIGS:
            raise ValueError(f"unknown config {self.config!r}; expected one of {CONFIGS}")
        if not self.seeds:
            raise ValueError(f"task {self.name!r} needs at least one seed")
        if self.n_per_class < 1 or self.subjects < 1:
            raise ValueError("n_per_class and subjects must be >= 1")
        if not self.time_budget_s > 0:
            raise ValueError(f"time_budget_s must be > 0 s, got {self.time_budget_s}")
        if self.population is not None:
            from human_models.population import get_population

            get_population(self.population)  # an unknown name is a ValueError naming the known
        if self.draw_layouts and self.data is not None:
            raise ValueError(f"task {self.name!r}: a recorded task cannot draw its layouts")

    def options_for(self, builtin: str) -> dict[str, Any]:
        """Extra options of built-in predictor `builtin` on this task."""
        return dict(self.predictor_options.get(builtin, {}))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types (what the suite hash and the pool workers get)."""
        d = asdict(self)
        for key, unset in _UNSET_FIELDS.items():  # absent, so that older suites keep their hashes
            if d[key] == unset:
                del d[key]
        d["seeds"] = list(self.seeds)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Task:
        """Inverse of `to_dict`."""
        return cls(
            **{
                **d,
                "seeds": tuple(d["seeds"]),
                "split": SplitSpec(**d["split"]),
                "online": OnlineSpec(**d["online"]),
            }
        )


@dataclass(frozen=True)
class Suite:
    """A frozen, versioned list of tasks."""

    name: str
    version: str
    tasks: tuple[Task, ...]
    description: str = ""

    def __post_init__(self) -> None:
        names = [t.name for t in self.tasks]
        if len(set(names)) != len(names):
            raise ValueError(f"task names must be unique in suite {self.name!r}: {names}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "version": self.version,
            "description": self.description,
            "tasks": [t.to_dict() for t in self.tasks],
        }

    def content_hash(self) -> str:
        """SHA-256 (hex, first 16 digits) of the canonical JSON of the suite."""
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode("utf-8")).hexdigest()[:16]

    def task(self, name: str) -> Task:
        """The task called `name` (`ValueError` if the suite has none)."""
        for t in self.tasks:
            if t.name == name:
                return t
        raise ValueError(f"suite {self.name!r} has no task {name!r}; tasks: {self.task_names}")

    @property
    def task_names(self) -> tuple[str, ...]:
        """The task names, in order."""
        return tuple(t.name for t in self.tasks)

    def with_tasks(self, tasks: tuple[Task, ...], suffix: str) -> Suite:
        """A derived suite (e.g. plus a user's recorded dataset); the version says so."""
        return Suite(self.name, f"{self.version}+{suffix}", tasks, self.description)


# Options the class-based baselines need where a motion class can have a single training reach.
_POOL = {"pft": {"small_classes": "pool"}, "gmm": {"small_classes": "pool"}}


#: the primary protocol of every task: a third of the people held out whole (new people)
_NEW_PEOPLE = 1 / 3
#: the people of the quick and standard tasks: the population fitted to the public recordings
#: (`human_models.population.RECORDED_POPULATION`, docs/results_population.md)
_PEOPLE = "recorded"


def _quick(
    name: str, layout: str, sensor: str, n_per_class: int, description: str, **kw: Any
) -> Task:
    """A task of the quick suite: seed 0, six people of whom a third are held out whole, a
    quarter of the rest's reaches also tested (seen people), 50 paired episodes, a 240 s
    budget (unless `kw` says otherwise)."""
    people = SplitSpec("random", test_fraction=0.25, unseen_people=_NEW_PEOPLE)
    split = kw.pop("split", None) or people
    online = OnlineSpec(n_episodes=50, confirm_candidates=2, confirm_episodes=10)
    return Task(
        name,
        layout,
        sensor,
        seeds=(0,),
        n_per_class=n_per_class,
        subjects=6,
        split=split,
        description=description,
        online=online,
        population=_PEOPLE,
        draw_layouts=True,
        **{"time_budget_s": 240.0, **kw},
    )


def _standard(
    name: str,
    layout: str,
    sensor: str,
    seeds: tuple[int, ...],
    n_per_class: int,
    split: SplitSpec,
    description: str,
    **kw: Any,
) -> Task:
    """A task of the standard suite: default configs, 12 people (a third held out whole, two
    of the rest for validation), 200 paired test episodes over the seeds."""
    return Task(
        name,
        layout,
        sensor,
        seeds=seeds,
        n_per_class=n_per_class,
        subjects=kw.pop("subjects", 12),
        split=split,
        config="default",
        online=OnlineSpec(n_episodes=200),
        description=description,
        population=_PEOPLE,
        draw_layouts=True,
        **kw,
    )


QUICK = Suite(
    name="quick",
    version="4",
    description="all six scenes, new people, small sizes, tiny configs of the learned baselines",
    tasks=(
        _quick(
            "sort_bins", "sort_bins", "vicon120", 12, "PFT 1-axis: 3 starts × 4 bins, Vicon 120 Hz"
        ),
        _quick("grid_2x2", "grid_2x2", "vicon120", 36, "PFT 2-axes: 2×2 grid, Vicon 120 Hz"),
        _quick(
            "grid_3x3_prior",
            "grid_3x3",
            "vicon120",
            12,
            "PFT task-prior study: 3×3 grid, task sequences, fitted task prior",
            prior="sequence",
            predictor_options=_POOL,
            max_test=48,
        ),
        _quick(
            "hint_grid",
            "hint_grid",
            "depthcam30",
            3,
            "HINT: 176 cells, free starts, held-out targets, depth camera 30 Hz",
            split=SplitSpec("target", test_fraction=0.15, unseen_people=_NEW_PEOPLE),
            predictor_options=_POOL,
            max_test=40,
            time_budget_s=300.0,
        ),
        _quick(
            "handover",
            "handover",
            "mediapipe30",
            36,
            "MEDIRL handover: 4 bowls, MediaPipe-like tracking 30 Hz",
        ),
        _quick(
            "assembly",
            "assembly",
            "kinect30",
            24,
            "FST-Trans assembly: 6 places, 12-step sequences, Kinect 30 Hz",
            predictor_options=_POOL,
            max_test=48,
            time_budget_s=300.0,
        ),
    ),
)

STANDARD = Suite(
    name="standard",
    version="4",
    description="the papers' protocols (PFT, HINT, MEDIRL, FST-Trans) on new people, default "
    "configs, 200 paired episodes per task",
    tasks=(
        # PFT Sec. V-A: 10 training reaches per class (here from 6 people), repeated sub-sampling
        _standard(
            "pft_1axis",
            "sort_bins",
            "vicon120",
            (0, 1, 2),
            24,
            SplitSpec("random", test_fraction=1 / 6, unseen_people=_NEW_PEOPLE),
            "PFT 1-axis (Sec. V-A): 12 classes, 10 training reaches per class",
            time_budget_s=1800.0,
        ),
        _standard(
            "pft_2axes",
            "grid_2x2",
            "vicon120",
            (0, 1, 2),
            50,
            SplitSpec("random", test_fraction=0.5, unseen_people=_NEW_PEOPLE),
            "PFT 2-axes (Sec. V-B): 2×2 grid, about 12 training reaches per class",
            time_budget_s=1800.0,
        ),
        _standard(
            "pft_task_prior",
            "grid_3x3",
            "vicon120",
            (0, 1, 2),
            18,
            SplitSpec("random", test_fraction=0.2, unseen_people=_NEW_PEOPLE),
            "PFT task-prior study (Sec. V-C): overlapping 3×3 grid, task sequences",
            prior="sequence",
            predictor_options=_POOL,
            time_budget_s=1800.0,
        ),
        # HINT Sec. 4: few training reaches per target, some targets never seen in training
        _standard(
            "hint_176",
            "hint_grid",
            "depthcam30",
            (0, 1),
            9,
            SplitSpec(
                "target+random", n_train_per_class=3, test_fraction=0.2, unseen_people=_NEW_PEOPLE
            ),
            "HINT (Sec. 4): 176 targets, held-out targets, depth camera",
            subjects=9,
            predictor_options=_POOL,
            max_test=150,
            time_budget_s=3600.0,
        ),
        # MEDIRL Sec. IV-A: four bowls, MediaPipe hand tracking at 30 Hz
        _standard(
            "medirl_handover",
            "handover",
            "mediapipe30",
            (0, 1, 2),
            50,
            SplitSpec("random", test_fraction=0.5, unseen_people=_NEW_PEOPLE),
            "MEDIRL handover (Sec. IV-A): 4 bowls, MediaPipe 30 Hz",
            time_budget_s=3600.0,
        ),
        # FST-Trans Sec. 4.1: multi-step assembly, Azure Kinect at 30 FPS, held-out people
        _standard(
            "fst_assembly",
            "assembly",
            "kinect30",
            (0, 1),
            50,
            SplitSpec("random", test_fraction=0.5, unseen_people=_NEW_PEOPLE),
            "FST-Trans assembly (Sec. 4.1): 12-step sequences, held-out people",
            predictor_options=_POOL,
            time_budget_s=3600.0,
        ),
    ),
)

#: `Task.data` of a task on a public dataset of `human_models.datasets`: this prefix + its name
DATASET_PREFIX = "dataset:"


def _recorded(name: str, split: SplitSpec, description: str) -> Task:
    """A task on public dataset `name` (fetched by the user, its pinned SHA-256 checked before
    it is read): the fitted layout, default configs, offline only (the envs replay the
    synthesized scenes)."""
    from human_models.datasets import get_entry

    return Task(
        f"{name}_new_people",
        "",
        "none",
        seeds=(0, 1),
        n_per_class=1,
        split=split,
        config="default",
        predictor_options=_POOL,
        online=OnlineSpec(n_episodes=0),
        data=DATASET_PREFIX + name,
        data_sha256=get_entry(name).sha256,
        time_budget_s=3600.0,
        description=description,
    )


RECORDED = Suite(
    name="recorded",
    version="2",
    description="public recordings, new people held out whole and the seen people's own "
    "held-out reaches (fetch each file first: reach-envs fetch NAME)",
    tasks=(
        # seed 0 holds actor A out (fitted on B), seed 1 actor B (fitted on A)
        _recorded(
            "kinect_intent",
            SplitSpec("random", test_fraction=0.25, unseen_people=0.5),
            "Kinect card making: 6 reach-and-take targets, one actor held out per seed, "
            "a quarter of the other's reaches per class tested (seen people)",
        ),
        _recorded(
            "roag",
            SplitSpec("random", test_fraction=0.2, unseen_people=2 / 7),
            "ROAG reaching: 49 goals, 7 participants, 2 held out whole, one reach per "
            "goal of the other five tested (seen people)",
        ),
    ),
)

SUITES: dict[str, Suite] = {"quick": QUICK, "standard": STANDARD, "recorded": RECORDED}


def get_suite(name: str | Suite) -> Suite:
    """The suite called `name` (a `Suite` is returned as is); unknown → `ValueError`."""
    return lookup(SUITES, name, Suite, "suite")


def recorded_task(path: str, *, layout: str | None = None, seed: int = 0) -> Task:
    """A task on a user's recorded dataset (``--data PATH``): random 50/50 split, no online part
    (the envs replay synthesized humans). The file's SHA-256 is part of the task, so editing the
    file changes the suite hash (and a file edited after this call is refused when loaded)."""
    return Task(
        name=f"recorded:{path}",
        layout=layout or "",
        sensor="none",
        seeds=(seed,),
        n_per_class=1,
        split=SplitSpec("random", test_fraction=0.5),
        config="tiny",
        predictor_options=_POOL,
        online=OnlineSpec(n_episodes=0),
        data=str(path),
        description=f"recorded dataset {path}",
        data_sha256=file_sha256(path),
    )
