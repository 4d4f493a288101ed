"""`ReachSource`: where each episode's reach comes from (synthesized, or a recorded dataset).

A reach is a pair (truth, observation) of `ReachTrajectory`s in world-frame metres, plus the task
prior of its history in sequence scenes. Draws use the env's RNG only.
"""

from __future__ import annotations

import os

import numpy as np

from human_models.data import ReachDataset, ReachTrajectory
from human_models.layouts import LAYOUT_NAMES, Layout, scene_rules
from human_models.prior import TaskPrior, procedure_sample
from human_models.reach_bounds import CHAINED_START_LIFT_M
from human_models.sensors import SensorPreset, apply_sensor, resample
from human_models.synthesis import SubjectProfile, make_subjects, sample_reach

#: Probability that a synthesized sequence follows the procedure (as `synthesize`'s default).
P_FOLLOW = 0.8
#: Seed of the synthetic subject pool (the same people in every env).
SUBJECT_SEED = 12345


def fill_nan(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Linear interpolation over NaN rows of (T, ...) `x` at times `t` (ends held)."""
    x = np.array(x, dtype=np.float64)
    flat = x.reshape(len(t), -1)
    ok = np.all(np.isfinite(flat), axis=1)
    if ok.all():
        return x
    if not ok.any():
        raise ValueError("a reach has no finite frame; cannot replay it")
    for c in range(flat.shape[1]):
        flat[~ok, c] = np.interp(t[~ok], t[ok], flat[ok, c])
    return flat.reshape(x.shape)


def check_observed(dataset: ReachDataset | None, observed: ReachDataset | None) -> None:
    """`observed` must be another view of `dataset`'s reaches: as many, in the same order, with
    the same targets and layout (``ValueError`` naming what differs)."""
    if observed is None:
        return
    if not isinstance(observed, ReachDataset):
        raise ValueError(f"observed must be a ReachDataset, got {type(observed).__name__}")
    if dataset is None:
        raise ValueError(
            "observed is the sensor's view of a dataset's reaches: pass that dataset as "
            "human_source (observed applies to no 'synth' source)"
        )
    if len(observed) != len(dataset):
        raise ValueError(
            f"observed has {len(observed)} reaches and human_source {len(dataset)}: it must "
            "hold one observation per reach, in the same order"
        )
    bad = np.flatnonzero(np.asarray(observed.targets) != np.asarray(dataset.targets))
    if bad.size:
        raise ValueError(
            f"observed reach {int(bad[0])} has target {observed[int(bad[0])].target}, its reach "
            f"in human_source {dataset[int(bad[0])].target}: pass the observations in the "
            "reaches' order"
        )
    if observed.layout.name != dataset.layout.name:
        raise ValueError(
            f"observed is of layout {observed.layout.name!r}, human_source of "
            f"{dataset.layout.name!r}"
        )


def _check_observed_rate(
    observed: ReachDataset | None, sensor: SensorPreset, explicit_sensor: bool
) -> None:
    """A sensor passed with `observed` must have its rate (it sets the env's step)."""
    if observed is None or not explicit_sensor or not sensor.rate_hz or not len(observed):
        return
    rate = float(observed[0].rate_hz)
    if abs(rate - float(sensor.rate_hz)) > 1e-6 * rate:
        raise ValueError(
            f"observed reaches are at {rate:g} Hz and sensor {sensor.name!r} at "
            f"{sensor.rate_hz:g} Hz: pass the sensor they were observed with, or none"
        )


def load_dataset(
    source: str | os.PathLike[str] | ReachDataset,
    layout: Layout,
    split: str | None,
    split_seed: int,
) -> ReachDataset | None:
    """The dataset of `source` (None for ``"synth"``), checked against `layout`, and its `split`
    (``None``, ``"train"`` or ``"test"`` of ``split("random", seed=split_seed)``)."""
    if isinstance(source, str) and source == "synth":
        if split is not None:
            raise ValueError("split applies to a dataset human_source, not 'synth'")
        return None
    if isinstance(source, str | os.PathLike):
        if not os.path.exists(source):
            raise ValueError(
                f"human_source {str(source)!r} is neither 'synth' nor an existing dataset file"
            )
        source = ReachDataset.load(source)
    if not isinstance(source, ReachDataset):
        raise ValueError(
            f"human_source must be 'synth', a ReachDataset or a path, got {type(source)}"
        )
    if source.layout.name != layout.name:
        raise ValueError(
            f"dataset layout {source.layout.name!r} does not match the scene's layout "
            f"{layout.name!r}; use the env of {source.layout.name!r} (one of {LAYOUT_NAMES})"
        )
    if split is not None:
        train, test = source.split("random", seed=split_seed)
        source = train if split == "train" else test
    if len(source) == 0:
        raise ValueError("the dataset (split) has no reaches")
    return source


class ReachSource:
    """Draws the reach of each episode.

    Args:
        layout: the scene.
        dataset: recorded (or saved synthetic) reaches to replay, or None to synthesize.
        sensor: the sensor preset of the observations.
        explicit_sensor: with a dataset, apply `sensor` to its truth (else replay the recorded
            observation as is).
        n_subjects: synthetic subject pool size.
        observed: with a dataset, the sensor's view of each of its reaches (same order),
            replayed as the observation (`check_observed`).
    """

    def __init__(
        self,
        layout: Layout,
        dataset: ReachDataset | None,
        sensor: SensorPreset,
        explicit_sensor: bool,
        n_subjects: int,
        observed: ReachDataset | None = None,
    ) -> None:
        check_observed(dataset, observed)
        _check_observed_rate(observed, sensor, explicit_sensor)
        self.layout = layout
        self.dataset = dataset
        self.observed = observed
        self.sensor = sensor
        self.explicit_sensor = explicit_sensor
        self.rate_hz = float(sensor.rate_hz or self._source_rate())
        self.subjects: list[SubjectProfile] = make_subjects(
            n_subjects, np.random.default_rng(SUBJECT_SEED), hand_side=layout.hand_side
        )
        self.prior = (
            TaskPrior.from_procedure(layout.procedure, layout.n_targets, p_follow=P_FOLLOW)
            if layout.sequences
            else None
        )
        self.chained = layout.sequences and scene_rules(layout).chained_starts
        seen = observed if observed is not None else dataset
        #: every reach has a 13-joint skeleton (always for synthesized reaches)
        self.has_skeleton = seen is None or all(tr.joints is not None for tr in seen)

    def _source_rate(self) -> float:
        seen = self.observed if self.observed is not None else self.dataset
        return float(self.layout.rate_hz if seen is None else seen[0].rate_hz)

    def sample(
        self, rng: np.random.Generator, reach: int | None = None
    ) -> tuple[ReachTrajectory, ReachTrajectory, np.ndarray | None]:
        """(truth, observation, task prior or None) of a new episode: the dataset's reach
        `reach` (no draw from `rng` for the choice), else a reach drawn with `rng`."""
        if self.dataset is not None:
            return (*self._replay(self.dataset, rng, reach), None)
        if reach is not None:
            raise ValueError(
                "options['reach'] picks a reach of a dataset human_source; this env "
                "synthesizes its reaches (human_source='synth')"
            )
        lay = self.layout
        subject = self.subjects[int(rng.integers(len(self.subjects)))]
        start_pos, prior = None, None
        if lay.sequences:
            assert self.prior is not None  # set whenever the layout has sequences
            seq = procedure_sample(lay, rng, P_FOLLOW)
            step = int(rng.integers(len(seq)))
            target = seq[step]
            prior = self.prior.probs(seq[:step])
            if self.chained and step > 0:  # continuous task: start at the last place
                start_pos = lay.targets[seq[step - 1]] + np.array([0.0, 0.0, CHAINED_START_LIFT_M])
        else:
            target = int(rng.integers(lay.n_targets))
        truth = sample_reach(
            lay, rng, target=target, subject=subject, rate_hz=self.rate_hz, start_pos=start_pos
        )
        return truth, apply_sensor(truth, self.sensor, rng), prior

    def _replay(
        self, dataset: ReachDataset, rng: np.random.Generator, reach: int | None
    ) -> tuple[ReachTrajectory, ReachTrajectory]:
        """A `dataset` reach (`reach`, else drawn): its truth with dropouts interpolated, and
        its observation (`observed`'s, else the recorded one or the sensor's view)."""
        i = int(rng.integers(len(dataset))) if reach is None else _reach_index(reach, dataset)
        rec = dataset[i]
        truth = rec.replace(
            hand=fill_nan(rec.t, rec.hand),
            joints=None if rec.joints is None else fill_nan(rec.t, rec.joints),
            arm_angles=None,
        )
        if self.observed is not None:
            return truth, self.observed[i]
        if not self.explicit_sensor:
            return truth, rec
        obs = apply_sensor(truth, self.sensor, rng)
        return (resample(truth, self.rate_hz) if self.sensor.rate_hz else truth), obs


def _reach_index(reach: object, dataset: ReachDataset) -> int:
    """`reach` as an index of `dataset` (``ValueError`` naming the valid range)."""
    n = len(dataset)
    if isinstance(reach, bool) or not isinstance(reach, int | np.integer) or not 0 <= reach < n:
        raise ValueError(
            f"options['reach'] must be the index of one of the dataset's {n} reaches "
            f"(an int in 0..{n - 1}), got {reach!r}"
        )
    return int(reach)
