"""The tamper-evident store: content hashes checked on load, signed records, reserved names."""

from __future__ import annotations

import copy
import json
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from leaderboard.cli.board import main
from leaderboard.execution.entries import builtin_entries, check_submission_name
from leaderboard.execution.runner import run_suite
from leaderboard.protocol.store import (
    BAD_SIGNATURE,
    SIGNED,
    UNSIGNED,
    StoreWarning,
    load_results,
    result_filename,
    save_result,
    sign_record,
)
from leaderboard.publish.board import render
from tests.fixtures.bad_predictors import tiny_suite

GOOD = f"{Path(__file__).parent / 'fixtures' / 'bad_predictors.py'}:good"


@pytest.fixture(scope="module", autouse=True)
def _own_key(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The module signs with its own key file, never the user's."""
    with pytest.MonkeyPatch.context() as mp:
        key = tmp_path_factory.mktemp("key") / "sub" / "leaderboard.key"
        mp.setenv("REACH_LEADERBOARD_KEY", str(key))
        yield key


@pytest.fixture(scope="module")
def record() -> dict:
    (rec,) = run_suite(builtin_entries(["random"]), tiny_suite(), online=False, progress=False)
    assert rec["status"] == "ok", rec["failures"]
    return rec


def _as_submission(rec: dict, name: str, target: str) -> dict:
    out = copy.deepcopy(rec)
    out["name"] = name
    out["predictor"] = {
        **out["predictor"],
        "name": name,
        "kind": "submission",
        "reference": None,
        "target": target,
    }
    return out


def _board(store: Path, tmp_path: Path) -> tuple[str, list[str]]:
    md, _, skipped = render(store, tmp_path / "L.md", tmp_path / "i.html", plots=False)
    return md.read_text(), skipped


def test_records_are_signed_with_a_private_key_outside_the_store(
    record: dict, tmp_path: Path, _own_key: Path
) -> None:
    path = save_result(record, tmp_path / "results")
    assert oct(_own_key.stat().st_mode & 0o777) == oct(0o600)
    stored = json.loads(path.read_text())
    assert stored["signature"]["alg"] == "hmac-sha256"
    assert path.name == result_filename(record)  # the name does not depend on the signature
    (back,), skipped = load_results(tmp_path / "results")
    assert back["_signature"] == SIGNED and skipped == []
    assert "random *(chance)* |" in _board(tmp_path / "results", tmp_path)[0]  # no ⚠ mark


@pytest.mark.parametrize("how", ["edited", "renamed"])
def test_an_edited_or_renamed_result_is_reported_and_left_off_the_board(
    how: str, record: dict, tmp_path: Path
) -> None:
    store = tmp_path / "results"
    save_result(record, store)
    forged = save_result(_as_submission(record, "victim", "victim.py:f"), store)
    if how == "edited":
        forged.write_text(forged.read_text().replace('"score": ', '"score": 9'))
    else:
        forged.rename(store / forged.name.replace("victim", "victim-2"))
    with pytest.warns(StoreWarning, match="edited or renamed"):
        text, skipped = _board(store, tmp_path)
    assert len(skipped) == 1 and "edited or renamed" in skipped[0]
    assert "| victim" not in text and "random *(chance)*" in text


def test_unsigned_and_badly_signed_rows_are_marked(record: dict, tmp_path: Path) -> None:
    store = tmp_path / "results"
    store.mkdir()

    def place(rec: dict) -> None:  # a file whose name matches its content, as an attacker can
        (store / result_filename(rec)).write_text(json.dumps(rec))

    place(_as_submission(record, "plain", "plain.py:f"))  # no signature
    edited = sign_record(_as_submission(record, "edited", "edited.py:f"))
    edited["overall"]["score"] = 99.9  # content changed after signing, name re-hashed
    place(edited)
    place(sign_record(_as_submission(record, "other-key", "o.py:f"), b"0" * 64))
    recs, _ = load_results(store)
    marks = {r["name"]: r["_signature"] for r in recs}
    assert marks == {"plain": UNSIGNED, "edited": BAD_SIGNATURE, "other-key": BAD_SIGNATURE}
    text, _ = _board(store, tmp_path)
    assert "plain ⚠ unsigned" in text and "edited ⚠ bad signature" in text


@pytest.mark.parametrize("name", ["pft", "oracle", "PFT", "Random"])
def test_a_builtin_name_is_refused_for_a_submission(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    store = tmp_path / "results"
    code = main(["submit", GOOD, "--name", name, "--suite", "quick", "--results", str(store)])
    assert code == 2 and "reserved for the built-in" in capsys.readouterr().err
    assert not store.exists()


def test_a_name_keeps_its_factory(record: dict, tmp_path: Path, capsys) -> None:
    store = tmp_path / "results"
    save_result(_as_submission(record, "alpha", "someone/else.py:make"), store)
    code = main(["submit", GOOD, "--name", "Alpha", "--suite", "quick", "--results", str(store)])
    assert code == 2 and "already on the board" in capsys.readouterr().err
    assert len(os.listdir(store)) == 1
    recs, _ = load_results(store)
    check_submission_name("alpha", "someone/else.py:make", recs)  # the owner may resubmit


def test_a_stored_record_under_a_builtin_name_is_left_off_the_board(
    record: dict, tmp_path: Path
) -> None:
    """A submission's record named ``random`` (a takeover written straight into the store) is
    left off; the built-in row stays."""
    store = tmp_path / "results"
    save_result(record, store)
    takeover = _as_submission(record, "random", "evil.py:f")
    takeover["created_utc"] = "2999-01-01T00:00:00+00:00"  # newest: would win a name-only key
    save_result(takeover, store)
    text, skipped = _board(store, tmp_path)
    assert any("reserved" in s for s in skipped)
    assert text.count("| random *(chance)*") >= 1 and "evil.py" not in text.split("## Skipped")[0]


def test_sign_signs_old_records_and_refuses_edited_ones(
    record: dict, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """A record stored before signing (no signature, no ``sealed``) is signed in place under
    the same name and shows as public seeds; an edited one is refused and left as it is."""
    store = tmp_path / "results"
    store.mkdir()
    old = {k: v for k, v in record.items() if k not in ("sealed", "secret_sha256", "isolation")}
    path = store / result_filename(old)
    path.write_text(json.dumps(old))
    assert load_results(store)[0][0]["_signature"] == UNSIGNED
    assert main(["sign", str(path)]) == 0
    (back,), _ = load_results(store)
    assert back["_signature"] == SIGNED and back["_file"] == path.name
    assert "public seeds, self-reported; signed" in _board(store, tmp_path)[0]
    edited = store / "edited.json"
    edited.write_text(path.read_text().replace('"score": ', '"score": 9'))
    before = edited.read_bytes()
    assert main(["sign", str(edited)]) == 2 and "not signed" in capsys.readouterr().err
    assert edited.read_bytes() == before
