"""The results store: one JSON file per result under ``<home>/results/``.

- The home is `default_home()` unless a folder is given: ``$REACH_LEADERBOARD_HOME`` if set,
  else ``./reach-leaderboard`` in the current directory (never the install folder). The board
  (`leaderboard.board`) is written there too. The committed board lives in ``docs/board/``.
- Each file holds one result record (`leaderboard.results.SuiteResult.to_record`) with
  ``schema`` = `RESULT_SCHEMA` and ``schema_version`` = `RESULT_SCHEMA_VERSION`.
- Its name is ``<suite>-<slug of the name>-<content hash>.json``, the hash being the first 16 hex
  digits of the SHA-256 of the canonical JSON, so two different results never share a name.
- Writes are atomic, fsynced and never overwrite (`human_models.fileio.atomic_write` with
  ``overwrite=False``): an existing file of the same name has the same content (same hash) and
  is left untouched, and two submissions at once both land.
- `load_results` skips unreadable, foreign or wrong-version files with a warning.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import warnings
from pathlib import Path
from typing import Any

from human_models.fileio import atomic_write
from leaderboard.results import RESULT_SCHEMA, RESULT_SCHEMA_VERSION

#: the environment variable naming the leaderboard's home folder
HOME_ENV = "REACH_LEADERBOARD_HOME"


def default_home() -> Path:
    """The leaderboard's home: ``$REACH_LEADERBOARD_HOME``, else ``./reach-leaderboard``.

    It holds ``results/`` (the store), ``LEADERBOARD.md`` and ``index.html``."""
    return Path(os.environ.get(HOME_ENV) or Path.cwd() / "reach-leaderboard")


def results_folder(results_dir: str | os.PathLike[str] | None = None) -> Path:
    """`results_dir`, or ``results/`` under `default_home`."""
    return Path(results_dir) if results_dir is not None else default_home() / "results"


class StoreWarning(UserWarning):
    """A file in the results store was skipped."""


def canonical_json(record: dict[str, Any]) -> str:
    """Sorted-key, compact JSON (what the content hash is computed on); NaN is refused."""
    return json.dumps(record, sort_keys=True, separators=(",", ":"), allow_nan=False)


def content_hash(record: dict[str, Any]) -> str:
    """First 16 hex digits of the SHA-256 of `canonical_json`."""
    return hashlib.sha256(canonical_json(record).encode("utf-8")).hexdigest()[:16]


def _slug(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9]+", "-", name).strip("-").lower()
    return s[:40] or "result"


def check_record(record: Any) -> None:
    """Raise `ValueError` unless `record` looks like a result of this schema version."""
    if not isinstance(record, dict):
        raise ValueError(f"a result must be a JSON object, got {type(record).__name__}")
    if record.get("schema") != RESULT_SCHEMA:
        raise ValueError(f"schema is {record.get('schema')!r}, expected {RESULT_SCHEMA!r}")
    if record.get("schema_version") != RESULT_SCHEMA_VERSION:
        raise ValueError(
            f"schema_version is {record.get('schema_version')!r}, expected "
            f"{RESULT_SCHEMA_VERSION} (re-run the submission with this version of reach-envs)"
        )
    for key in ("name", "suite", "tasks", "overall"):
        if key not in record:
            raise ValueError(f"result has no {key!r} field")
    suite = record["suite"]
    if not isinstance(suite, dict) or not {"name", "version", "hash"} <= set(suite):
        raise ValueError("result's 'suite' must have name, version and hash")


def result_filename(record: dict[str, Any]) -> str:
    """``<suite>-<slug of the name>-<content hash>.json``."""
    return f"{_slug(record['suite']['name'])}-{_slug(record['name'])}-{content_hash(record)}.json"


def save_result(record: dict[str, Any], results_dir: str | os.PathLike[str] | None = None) -> Path:
    """Write `record` atomically to the store; returns its path (never overwrites a file)."""
    check_record(record)
    text = json.dumps(record, sort_keys=True, indent=1, allow_nan=False) + "\n"
    final = results_folder(results_dir) / result_filename(record)
    return atomic_write(final, text, overwrite=False, fsync=True)


def load_result(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read one result file; `ValueError` if it is not a valid result."""
    try:
        record = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: unreadable ({exc})") from exc
    check_record(record)
    return record


def load_results(
    results_dir: str | os.PathLike[str] | None = None,
) -> tuple[list[dict[str, Any]], list[str]]:
    """Every valid result in the store (sorted by file name) and one warning per skipped file
    (also issued as a `StoreWarning`)."""
    folder = results_folder(results_dir)
    records: list[dict[str, Any]] = []
    skipped: list[str] = []
    if not folder.is_dir():
        return records, skipped
    for path in sorted(folder.iterdir()):
        if path.name.startswith(".") or not path.is_file():
            continue
        if path.suffix != ".json":
            msg = f"skipped {path.name}: not a .json result file"
        else:
            try:
                rec = load_result(path)
            except ValueError as exc:
                msg = f"skipped {path.name}: {exc}"
            else:
                rec["_file"] = path.name
                records.append(rec)
                continue
        skipped.append(msg)
        warnings.warn(msg, StoreWarning, stacklevel=2)
    return records, skipped
