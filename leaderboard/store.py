"""The results store: one JSON file per result under ``leaderboard/results/``.

- Each file holds one result record (`leaderboard.runner.make_result`) with ``schema`` =
  `RESULT_SCHEMA` and ``schema_version`` = `RESULT_SCHEMA_VERSION`.
- Its name is ``<suite>-<slug of the name>-<content hash>.json``, the hash being the first 16 hex
  digits of the SHA-256 of the canonical JSON, so two different results never share a name.
- Writes are atomic and never overwrite: the JSON goes to a temporary file in the same directory
  (flushed and fsynced), which is then hard-linked to its final name (`os.link` fails if the name
  exists, where `os.replace` would overwrite) and unlinked; on file systems without hard links
  `os.replace` is used after an existence check. An existing file of the same name has the same
  content (same hash) and is left untouched. Two submissions at once therefore both land.
- `load_results` skips unreadable, foreign or wrong-version files with a warning.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import tempfile
import warnings
from pathlib import Path
from typing import Any

from leaderboard.runner import RESULT_SCHEMA, RESULT_SCHEMA_VERSION

#: the default store, next to this module
DEFAULT_RESULTS_DIR = Path(__file__).resolve().parent / "results"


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
    return f"{_slug(record['suite']['name'])}-{_slug(record['name'])}-{content_hash(record)}.json"


def save_result(record: dict[str, Any], results_dir: str | os.PathLike[str] | None = None) -> Path:
    """Write `record` atomically to the store; returns its path (never overwrites a file)."""
    check_record(record)
    folder = Path(results_dir) if results_dir is not None else DEFAULT_RESULTS_DIR
    folder.mkdir(parents=True, exist_ok=True)
    text = json.dumps(record, sort_keys=True, indent=1, allow_nan=False) + "\n"
    final = folder / result_filename(record)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".json", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        try:
            os.link(tmp, final)
        except FileExistsError:
            pass  # same name = same content hash: the result is already stored
        except OSError:  # no hard links on this file system
            if not final.exists():
                os.replace(tmp, final)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return final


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
    folder = Path(results_dir) if results_dir is not None else DEFAULT_RESULTS_DIR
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
