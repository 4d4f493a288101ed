"""The results store: one JSON file per result under ``<home>/results/``.

- The home is `default_home()` unless a folder is given: ``$REACH_LEADERBOARD_HOME`` if set,
  else ``./reach-leaderboard`` in the current directory (never the install folder). The board
  (`leaderboard.publish.board`) is written there too. The committed board lives in ``docs/board/``.
- Each file holds one result record (`leaderboard.protocol.results.SuiteResult.to_record`) with
  ``schema`` = `RESULT_SCHEMA` and ``schema_version`` = `RESULT_SCHEMA_VERSION`.
- Its name is ``<suite>-<slug of the name>-<content hash>.json``, the hash being the first 16 hex
  digits of the SHA-256 of the canonical JSON (without the signature), so two different results
  never share a name. `load_results` recomputes it and skips (and reports) a file whose name does
  not match: an edited or renamed result never reaches the board.
- Each record is signed (``signature``: HMAC-SHA256 of the canonical JSON) with the
  leaderboard's key, a file outside the repository (`key_path`: ``$REACH_LEADERBOARD_KEY``, else
  ``~/.config/reach-envs/leaderboard.key``) created with mode 0600 on first use. Loading marks
  each record's ``_signature`` as `SIGNED`, `UNSIGNED`, `BAD_SIGNATURE` or `UNVERIFIED` (no key
  here to check it with); the board shows every row that is not signed as such.
- Writes are atomic, fsynced and never overwrite (`human_models.fileio.atomic_write` with
  ``overwrite=False``): an existing file of the same name has the same content (same hash) and
  is left untouched, and two submissions at once both land.
- `load_results` skips unreadable, foreign or wrong-version files with a warning.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import re
import secrets
import warnings
from pathlib import Path
from typing import Any

from human_models.fileio import atomic_write
from leaderboard.protocol.results import RESULT_SCHEMA, RESULT_SCHEMA_VERSION

#: the environment variable naming the leaderboard's home folder
HOME_ENV = "REACH_LEADERBOARD_HOME"
#: the environment variable naming the leaderboard's signing-key file
KEY_ENV = "REACH_LEADERBOARD_KEY"
#: the field of a stored record holding its signature
SIGNATURE_FIELD = "signature"
#: what `load_results` finds of a record's signature (its ``_signature``)
SIGNED, UNSIGNED, BAD_SIGNATURE, UNVERIFIED = "signed", "unsigned", "bad signature", "unverified"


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


def unsigned(record: dict[str, Any]) -> dict[str, Any]:
    """`record` without its signature and without the ``_`` fields `load_results` adds."""
    return {k: v for k, v in record.items() if k != SIGNATURE_FIELD and not k.startswith("_")}


def content_hash(record: dict[str, Any]) -> str:
    """First 16 hex digits of the SHA-256 of the `canonical_json` of the `unsigned` record."""
    return hashlib.sha256(canonical_json(unsigned(record)).encode("utf-8")).hexdigest()[:16]


# -- signing ---------------------------------------------------------------------------------------


def key_path() -> Path:
    """The signing-key file: ``$REACH_LEADERBOARD_KEY``, else
    ``~/.config/reach-envs/leaderboard.key`` (keep it outside the repository and the store)."""
    env = os.environ.get(KEY_ENV)
    return Path(env) if env else Path.home() / ".config" / "reach-envs" / "leaderboard.key"


def signing_key(*, create: bool = True) -> bytes | None:
    """The leaderboard's HMAC key (created, mode 0600, when missing and `create`), or None."""
    path = key_path()
    if not path.exists() and create:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:  # another process created it first: read theirs
            pass
        else:
            with os.fdopen(fd, "w") as fh:
                fh.write(secrets.token_hex(32) + "\n")
    try:
        text = path.read_text(encoding="ascii").strip()
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"signing key {path}: unreadable ({exc}); fix or delete it") from exc
    if len(text) < 32:
        raise ValueError(f"signing key {path}: too short; delete it to create a new one")
    return text.encode("ascii")


def _mac(record: dict[str, Any], key: bytes) -> str:
    msg = canonical_json(unsigned(record)).encode("utf-8")
    return hmac.new(key, msg, hashlib.sha256).hexdigest()


def key_id(key: bytes) -> str:
    """A public name of `key` (first 16 hex digits of its SHA-256)."""
    return hashlib.sha256(key).hexdigest()[:16]


def sign_record(record: dict[str, Any], key: bytes | None = None) -> dict[str, Any]:
    """`record` with its ``signature`` (HMAC-SHA256 with `key`, default `signing_key`)."""
    key = key if key is not None else signing_key()
    if key is None:
        raise ValueError(f"no signing key at {key_path()}")
    sig = {"alg": "hmac-sha256", "key_id": key_id(key), "mac": _mac(record, key)}
    return {**unsigned(record), SIGNATURE_FIELD: sig}


def verify_record(record: dict[str, Any], key: bytes | None) -> str:
    """`SIGNED`, `UNSIGNED`, `BAD_SIGNATURE` (edited, or signed with another key) or
    `UNVERIFIED` (no key to check with)."""
    sig = record.get(SIGNATURE_FIELD)
    if not isinstance(sig, dict):
        return UNSIGNED
    if key is None:
        return UNVERIFIED
    good = sig.get("key_id") == key_id(key) and isinstance(sig.get("mac"), str)
    return SIGNED if good and hmac.compare_digest(sig["mac"], _mac(record, key)) else BAD_SIGNATURE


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
    """Sign `record` (`sign_record`) and write it atomically to the store; returns its path
    (never overwrites a file)."""
    check_record(record)
    signed = sign_record(record)
    final = results_folder(results_dir) / result_filename(signed)
    return atomic_write(final, _text(signed), overwrite=False, fsync=True)


def _text(record: dict[str, Any]) -> str:
    """What a result file holds: indented, key-sorted JSON."""
    return json.dumps(record, sort_keys=True, indent=1, allow_nan=False) + "\n"


def sign_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Re-write the stored result at `path` signed with this leaderboard's key (for records
    stored before signing, or under another key); returns the signed record.

    Raises:
        ValueError: not a result, or its name is not its content hash (edited or renamed).
    """
    path = Path(path)
    record = load_result(path)
    if path.name != result_filename(record):
        raise ValueError(
            f"{path}: its name is not its content hash (edited or renamed); not signed"
        )
    signed = sign_record(record)
    atomic_write(path, _text(signed), fsync=True)
    return signed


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
    """Every valid result in the store (sorted by file name; ``_file`` and ``_signature`` set,
    see `verify_record`) and one warning per skipped file (also issued as a `StoreWarning`): not
    a result, or a name that does not match the content hash (edited or renamed)."""
    folder = results_folder(results_dir)
    records: list[dict[str, Any]] = []
    skipped: list[str] = []
    if not folder.is_dir():
        return records, skipped
    key = signing_key(create=False)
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
                expected = result_filename(rec)
                if path.name == expected:
                    rec["_file"], rec["_signature"] = path.name, verify_record(rec, key)
                    records.append(rec)
                    continue
                msg = (
                    f"skipped {path.name}: its content hashes to {expected}; the file was edited "
                    "or renamed after it was stored (restore it, or delete it and submit again)"
                )
        skipped.append(msg)
        warnings.warn(msg, StoreWarning, stacklevel=2)
    return records, skipped
