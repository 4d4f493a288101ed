"""The table of public recorded datasets: where each file is (pinned to a commit), its SHA-256,
its converter to a `ReachDataset` and its dataset card."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from human_models.data import ReachDataset
from human_models.datasets.kinect import KINECT_RATE_HZ, TARGET_NAMES
from human_models.datasets.kinect import convert as convert_kinect
from human_models.datasets.roag import ROAG_RATE_HZ
from human_models.datasets.roag import convert as convert_roag
from human_models.names import lookup

Converter = Callable[[Path, float | None], ReachDataset]
"""A converter: (the verified file, a rate override in Hz or None) -> the dataset."""

#: What every card says about redistribution (the repositories state no licence).
NOT_REDISTRIBUTED = (
    "No licence is stated in the repository at the pinned commit, so all rights stay with its "
    "owners. reach-envs does not redistribute the file: `reach-envs fetch` downloads it from the "
    "owners' repository for your own use. Respect the owners' terms and cite their work."
)


class DatasetError(ValueError):
    """A public dataset cannot be fetched or loaded; the message names the fix."""


class ChecksumError(DatasetError):
    """A file's SHA-256 is not the pinned one (the file is neither kept nor parsed)."""


class DownloadError(DatasetError):
    """The download failed (no network, HTTP error); the message names the URL and ``--from``."""


class DatasetMissingError(DatasetError):
    """The dataset's file is not in the data folder yet; the message names the fetch command."""


@dataclass(frozen=True)
class DatasetCard:
    """What a user should know before using a dataset (plain text, Markdown allowed)."""

    title: str
    source: str
    reference: str
    licence: str
    people: str
    reaches: str
    targets: str
    rate: str
    units: str
    axes: str
    split: str
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class DatasetEntry:
    """One public dataset file.

    Attributes:
        name: the registry name (``reach-envs fetch NAME``).
        owner, repo, commit, path: the file in a GitHub repository, pinned to a 40-hex commit.
        sha256: the file's SHA-256 (hex); checked before any parsing.
        convert: the converter (called only on a verified file).
        card: the dataset card.
    """

    name: str
    owner: str
    repo: str
    commit: str
    path: str
    sha256: str
    convert: Converter
    card: DatasetCard

    @property
    def url(self) -> str:
        """The file's download address, pinned to the commit."""
        return (
            f"https://raw.githubusercontent.com/{self.owner}/{self.repo}/{self.commit}/{self.path}"
        )

    @property
    def repo_url(self) -> str:
        """The repository's page at the pinned commit."""
        return f"https://github.com/{self.owner}/{self.repo}/tree/{self.commit}"

    @property
    def filename(self) -> str:
        """The local file name (the file's name in the repository)."""
        return self.path.rsplit("/", 1)[-1]


_KINECT_REPO = ("intelligent-control-lab", "Intent_Traj_Prediction")
_KINECT_COMMIT = "7e2d7fcb984031ce7ab8b5bb5ed10b3cf73191fc"
_ROAG_REPO = ("maihh97", "human-inspired-robot-reaching-motions")
_ROAG_COMMIT = "cf6f01bfb79d80339e546773c28429b0d20ef286"


def _tree(owner_repo: tuple[str, str], commit: str) -> str:
    return f"https://github.com/{owner_repo[0]}/{owner_repo[1]}/tree/{commit}"


_KINECT_CARD = DatasetCard(
    title="Kinect card-making intentions (right arm, 12 actions)",
    source=_tree(_KINECT_REPO, _KINECT_COMMIT) + ", file `data/human_kinect.pkl`",
    reference=(
        "Abuduweili, Li, Liu, *Adaptable Human Intention and Trajectory Prediction for "
        "Human-Robot Collaboration*, arXiv:1909.05089 (2019)"
    ),
    licence=NOT_REDISTRIBUTED,
    people=(
        "2: actor A (the file's `train` and `valid` parts, subject `A`) and actor B (its "
        "`test` part, subject `B`)"
    ),
    reaches=(
        "the trajectories of the six reach-and-take actions (0-based actions 0, 1, 3, 4, 6, 9); "
        "the manipulations and the return motion (actions 2, 5, 7, 8, 10, 11) are dropped. "
        "`reach-envs fetch kinect_intent --summary` prints the counts"
    ),
    targets=(
        "6 items at fixed places: " + ", ".join(TARGET_NAMES) + "; their positions are "
        "fitted at the mean reach end points (`fit_layout`)"
    ),
    rate=(
        f"{KINECT_RATE_HZ:g} Hz, approximate: the file has no time stamps and the repository's "
        "README states no rate, so frames are taken as uniformly spaced at this assumed rate "
        "(`load_dataset('kinect_intent', rate_hz=...)` sets another)"
    ),
    units="right-arm (hand) positions in cm in the file, converted to m",
    axes=(
        "as in the file (not re-oriented); the fitted layout's table, person and robot "
        "placement assume z up"
    ),
    split=(
        'cross-person: `ds.split("subject", test_subjects=["B"])` trains on actor A and tests '
        "on actor B, as the file's own split does"
    ),
    notes=(
        "The file is a joblib pickle, i.e. code: it is unpickled only after its SHA-256 matches "
        "the pinned digest.",
    ),
)

_ROAG_CARD = DatasetCard(
    title="Human-inspired robot reaching motions (7 participants, 49 goals)",
    source=_tree(_ROAG_REPO, _ROAG_COMMIT) + ", file `all_participants_data.zip`",
    reference=(
        "Human Inspired Robot Reaching Motions, summer-school project at the Manipulation and "
        "Touch Lab, Imperial College London (repository README)"
    ),
    licence=NOT_REDISTRIBUTED,
    people="7 participants (one CSV `pNN_h_complete_data.csv` each; subjects `p01`, `p02`, ...)",
    reaches=(
        "one per run of consecutive rows with the same `interval_label` (label 0 or empty: "
        "between reaches); the pinned files hold one reach per goal and participant, back to "
        "back, each from the rest position to the goal (the return motions are not in the "
        "files). `reach-envs fetch roag --summary` prints the counts"
    ),
    targets=(
        "the 49 goals: one target per `interval_label` (1-49) across all participants, named "
        "`goal_<label>`; target positions are fitted at the mean end points of the hand marker "
        "(`fit_layout`). Only `p01`'s file has the recorded goal columns (`goal_x/y/z`, constant "
        "within a reach to 1 mm, checked); they are kept in `layout.meta['goals_m']` (None for a "
        "goal no file records) and each reach's `meta['goal_m']`"
    ),
    rate=(
        f"{ROAG_RATE_HZ:g} Hz, an ASSUMPTION: neither the CSVs, the README, the repository's "
        "scripts nor its `1-Project Information.pdf` state the sampling rate, so durations and "
        "speeds scale with it (`load_dataset('roag', rate_hz=...)` sets the true rate)"
    ),
    units=(
        "positions in mm in the files (hand `h_Wrist_Mid_*`, identical to `h_Wrist_*` in the "
        "pinned files; goals `goal_*`), converted to m"
    ),
    axes="as in the files (motion-capture frame, not re-oriented)",
    split='by participant: `ds.split("subject", test_subjects=[...])`',
    notes=(
        "Hand = the `h_Wrist_Mid_*` marker (`h_Wrist_*` where a file has no mid-wrist marker). "
        "The shoulder, elbow and wrist markers are not kept: `ReachTrajectory.joints` is the "
        "full 13-joint skeleton, and the nine joints the files lack would be all-NaN, which the "
        "env's replay and the skeleton forecasters cannot use. Joint angles are not read.",
        "The goals are a 7 × 7 grid in the files' x-z plane spanning about 1.7 m × 1.7 m "
        "(neighbours about 25 cm apart): the whole body moves, the shoulder marker by up to a "
        "metre, so these reaches are much longer than a seated person's at a table.",
    ),
)

#: Every public dataset, by name.
DATASETS: dict[str, DatasetEntry] = {
    "kinect_intent": DatasetEntry(
        name="kinect_intent",
        owner=_KINECT_REPO[0],
        repo=_KINECT_REPO[1],
        commit=_KINECT_COMMIT,
        path="data/human_kinect.pkl",
        sha256="adc9017bd396f2503056c0a8578caa17ed7330e5f01bb034d3b566e5e49c639b",
        convert=convert_kinect,
        card=_KINECT_CARD,
    ),
    "roag": DatasetEntry(
        name="roag",
        owner=_ROAG_REPO[0],
        repo=_ROAG_REPO[1],
        commit=_ROAG_COMMIT,
        path="all_participants_data.zip",
        sha256="61ad4b6b66d09dc208fc97eac3e31422239c513065f6bed130a86f0a8ecd726b",
        convert=convert_roag,
        card=_ROAG_CARD,
    ),
}


def get_entry(name: str) -> DatasetEntry:
    """The registry entry `name` (looked up at call time, so a test may replace an entry).

    Raises:
        ValueError: an unknown name (the message lists the known ones).
    """
    return lookup(DATASETS, name, DatasetEntry, "dataset")
