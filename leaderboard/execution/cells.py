"""The cells of a leaderboard run, their content keys and the cell cache.

A run of entries on a suite is a set of independent *cells*: one per (entry, task, seed) for a
predictor (its fit, tuning, offline scoring and paired online episodes on that seed), one per
(entry, task) for a trained policy (its online part runs every seed in one sandbox).
`leaderboard.execution.runner` runs the cells on an executor (`leaderboard.execution.executors`) and
assembles each task's result from its cells exactly as a single process would.

Each cell has a content key (`cell_key`): the SHA-256 of the suite's hash, the task, the
entry's factory target, options and kind, the seed, the online switch, the seal's fingerprint,
this code's version (`code_version`: the sources of the four packages, the weights they ship
(``*.npz``: a retrained built-in is new code) and the versions of the libraries that compute
scores) and, for a submission or a policy, the digest of its code or run
folder (`entry_code`). A finished cell is stored in the cache (`CellCache`, under
``<leaderboard home>/cells/``, a folder of mode 0700, files 0600: a cell holds test targets) as
one file named by its key, written atomically and signed with the leaderboard's key (HMAC-SHA256,
`leaderboard.protocol.store.signing_key`), so a re-run of the same cells skips them (a killed run
resumes) and a cached cell is never used across a code, suite, seal or submission change, nor after
its file was edited (a bad signature is a miss).

A sealed run sends its cells a `CellSeal`: the hidden seeds of the cell's public seeds only,
never the seal's key (`leaderboard.trust.seal`), so no worker or Ray object holds the key.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import pickle
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from human_models.fileio import BoundedReadError, atomic_write, check_folder
from leaderboard.execution.entries import Entry
from leaderboard.protocol.suites import Suite, Task
from leaderboard.trust.seal import SPLIT_TAG, SYNTHESIS_TAG, Seal

#: version of the cell key and of a cached cell's file (bump when either changes)
CELL_FORMAT = 1
#: the cache's folder under the leaderboard home
CELLS_DIR = "cells"
#: the packages whose sources make up `code_version`
CODE_PACKAGES: tuple[str, ...] = ("human_models", "reach_envs", "baselines", "leaderboard")
#: libraries whose versions change scores (part of `code_version`)
SCORE_LIBRARIES: tuple[str, ...] = (
    "numpy",
    "scipy",
    "scikit-learn",
    "torch",
    "pybullet",
    "gymnasium",
    "stable-baselines3",
    "ruckig",
)
#: largest file hashed into a submission's or run folder's digest, bytes
MAX_HASHED_BYTES = 256 * 2**20
_MAGIC = b"reach-envs-cell\n"


@dataclass(frozen=True, repr=False)
class CellSeal(Seal):
    """The part of a `Seal` a cell needs: the hidden seeds of its public seeds (key 0).

    Attributes:
        seeds: ``(public seed, tag, hidden seed)`` triples (`Seal.seed`).
    """

    seeds: tuple[tuple[int, int, int], ...] = ()

    @classmethod
    def of(cls, seal: Seal, seeds: Iterable[int]) -> CellSeal:
        """The hidden seeds of `seeds` under `seal` (synthesis and split tags)."""
        triples = tuple(
            (int(s), t, seal.seed(int(s), t)) for s in seeds for t in (SYNTHESIS_TAG, SPLIT_TAG)
        )
        return cls(0, seal.fingerprint, seal.files, triples)

    def seed(self, seed: int, tag: int) -> int:
        for s, t, hidden in self.seeds:
            if s == int(seed) and t == int(tag):
                return hidden
        raise KeyError(f"this cell's seal holds no hidden seed for seed {seed}, tag {tag:#x}")


@dataclass(frozen=True)
class CellTest:
    """What pooling reads of a seed's test reaches: their targets and layout."""

    targets: np.ndarray
    layout: Any


@dataclass(frozen=True)
class CellData:
    """What pooling the seeds (`leaderboard.protocol.scoring.task_result`) reads of a seed's
    `leaderboard.protocol.data.TaskData`; a cell keeps this instead of the reaches themselves."""

    seen: np.ndarray
    person_seen: np.ndarray
    primary: np.ndarray
    test: CellTest

    @classmethod
    def of(cls, data: Any) -> CellData:
        """The part of `data` (a `TaskData`) pooling reads."""
        return cls(
            np.asarray(data.seen),
            np.asarray(data.person_seen),
            np.asarray(data.primary),
            CellTest(np.asarray(data.test.targets), data.test.layout),
        )


@dataclass(frozen=True)
class Cell:
    """One independent unit of a run.

    Attributes:
        entry, task: what is scored where.
        seed: the task seed of the cell, None for a policy entry (every seed in one cell).
        key: the content key (`cell_key`); None: never cached (code of unknown origin).
    """

    entry: Entry
    task: Task
    seed: int | None
    key: str | None

    @property
    def label(self) -> str:
        """``entry / task / seed`` (progress bar, job key)."""
        return f"{self.entry.name} / {self.task.name}" + (
            "" if self.seed is None else f" / seed {self.seed}"
        )

    @property
    def seeds(self) -> tuple[int, ...]:
        """The task seeds this cell covers."""
        return tuple(self.task.seeds) if self.seed is None else (self.seed,)


def _digest_files(paths: Iterable[Path], root: Path, h: Any) -> None:
    """Each regular file of `paths` (its path relative to `root`, its size and its bytes, read
    in 1 MiB blocks) into `h`; symbolic links by their target text (never followed),
    ``__pycache__`` skipped, a file over `MAX_HASHED_BYTES` by its size only."""
    for p in sorted(paths):
        if "__pycache__" in p.parts:
            continue
        rel = str(p.relative_to(root)).encode()
        if p.is_symlink():
            h.update(b"L" + rel + b"\0" + os.readlink(p).encode() + b"\0")
            continue
        if not p.is_file():
            continue
        size = p.stat().st_size
        h.update(b"F" + rel + b"\0" + str(size).encode() + b"\0")
        if size <= MAX_HASHED_BYTES:
            with open(p, "rb") as fh:
                while block := fh.read(1 << 20):
                    h.update(block)


@lru_cache(maxsize=1)
def code_version() -> str:
    """SHA-256 (hex) of the sources and shipped weights of `CODE_PACKAGES` and of
    `SCORE_LIBRARIES`' versions."""
    from importlib import metadata

    h = hashlib.sha256(f"cell-format {CELL_FORMAT}\0python {sys.version_info[:2]}\0".encode())
    for name in CODE_PACKAGES:
        init = __import__(name).__file__
        assert init is not None, f"{name} is a regular package"
        root = Path(init).resolve().parent
        _digest_files([*root.rglob("*.py"), *root.rglob("*.npz")], root.parent, h)
    for lib in SCORE_LIBRARIES:
        try:
            h.update(f"{lib}={metadata.version(lib)}\0".encode())
        except metadata.PackageNotFoundError:
            h.update(f"{lib}=-\0".encode())
    return h.hexdigest()


def _module_path(module: str) -> Path | None:
    """Where `module`'s code is (its top-level package folder or module file), looked up on
    ``sys.path`` without importing anything (a submission never runs in the driver); a path
    is a file submission's module or a policy's run folder."""
    if module.endswith(".py") or "/" in module or os.sep in module:
        p = Path(module)
        return p if p.is_file() or (p.is_dir() and not module.endswith(".py")) else None
    top = module.split(".")[0]
    for base in sys.path:
        for cand in (Path(base or ".") / top, Path(base or ".") / f"{top}.py"):
            if cand.is_dir() or cand.is_file():
                return cand
    return None


def entry_code(entry: Entry) -> str | None:
    """Digest of the code `entry` runs beyond this package: '' for a built-in (covered by
    `code_version`), the files of a submission's package, of a file submission's whole folder
    (the helpers it imports) or of a policy's run folder otherwise; None when they cannot be
    found (such cells are never cached)."""
    if entry.trusted:
        return ""
    module = entry.spec.target.rpartition(":")[0]
    path = _module_path(module)
    if path is None or not path.exists():
        return None
    if path.is_file() and (module.endswith(".py") or "/" in module or os.sep in module):
        path = path.resolve().parent  # a file submission may import anything of its folder
    h = hashlib.sha256()
    if path.is_dir():
        from leaderboard.trust.sandbox import MAX_FOLDER_BYTES, MAX_FOLDER_FILES

        try:  # a folder beyond the caps is refused by the sandbox: never cached
            check_folder(path, MAX_FOLDER_BYTES * 4, MAX_FOLDER_FILES, "")
        except (BoundedReadError, OSError):
            return None
        _digest_files(path.rglob("*"), path, h)
    else:
        _digest_files([path], path.parent, h)
    return h.hexdigest()


def cell_key(
    entry: Entry, task: Task, seed: int | None, suite: Suite, *, online: bool, seal: Seal | None
) -> str | None:
    """The content key of a cell (see the module docstring); None when `entry_code` is."""
    code = entry_code(entry)
    if code is None:
        return None
    spec = entry.spec_for(task)
    blob = json.dumps(
        {
            "format": CELL_FORMAT,
            "suite": [suite.name, suite.content_hash],
            "task": task.to_dict(),
            "kind": entry.kind,
            "spec": spec.to_dict(),
            "seed": seed,
            "online": bool(online),
            "seal": None if seal is None else seal.fingerprint,
            "code": code_version(),
            "entry_code": code,
        },
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()


def make_cells(
    entries: Sequence[Entry], suite: Suite, *, online: bool, seal: Seal | None
) -> list[Cell]:
    """The cells of `entries` on `suite`, entry by entry, task by task, seed by seed."""
    out = []
    for e in entries:
        for t in suite.tasks:
            out += [
                Cell(e, t, s, cell_key(e, t, s, suite, online=online, seal=seal))
                for s in e.cell_seeds(t)
            ]
    return out


def default_cells_folder() -> Path:
    """``cells/`` under the leaderboard home (`leaderboard.protocol.store.default_home`)."""
    from leaderboard.protocol.store import default_home

    return default_home() / CELLS_DIR


class CellCache:
    """Finished cells, one signed file each, named by the cell key.

    Args:
        folder: the cache folder (default `default_cells_folder`).
        key: the HMAC key (default the leaderboard's signing key, `leaderboard.protocol.store`).
    """

    def __init__(self, folder: str | os.PathLike[str] | None = None, key: bytes | None = None):
        from leaderboard.protocol.store import signing_key

        self.folder = Path(folder) if folder is not None else default_cells_folder()
        self._key = key if key is not None else signing_key()
        #: keys read from / written to the cache by this object
        self.hits: list[str] = []
        self.writes: list[str] = []

    def path(self, key: str) -> Path:
        """The file of the cell `key`."""
        return self.folder / key[:2] / f"{key}.cell"

    def _mac(self, body: bytes) -> bytes:
        return hmac.new(self._key or b"", body, hashlib.sha256).digest()

    def get(self, cell: Cell) -> Any | None:
        """The cached result of `cell`, or None (not cached, never cacheable, unreadable or a
        bad signature: the cell runs again)."""
        if cell.key is None:
            return None
        try:
            blob = self.path(cell.key).read_bytes()
        except OSError:
            return None
        n = len(_MAGIC)
        head, mac, body = blob[:n], blob[n : n + 32], blob[n + 32 :]
        if head != _MAGIC or not hmac.compare_digest(mac, self._mac(body)):
            return None
        try:
            value = pickle.loads(body)  # signed by this leaderboard: written by `put`
        except Exception:
            return None
        self.hits.append(cell.key)
        return value

    def put(self, cell: Cell, value: Any) -> Path | None:
        """Store `value` as the result of `cell` (atomically); its path (None: not cacheable)."""
        if cell.key is None:
            return None
        body = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
        for folder in (self.folder, self.path(cell.key).parent):  # the owner's only
            folder.mkdir(mode=0o700, parents=True, exist_ok=True)
            os.chmod(folder, 0o700)
        blob = _MAGIC + self._mac(body) + body
        path = atomic_write(self.path(cell.key), blob, file_mode=0o600)
        self.writes.append(cell.key)
        return path
