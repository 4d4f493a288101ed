"""Information flow of a sealed run: every byte the parent sends to a child, recorded during a
sealed quick run (one task, offline and online, a file submission and a built-in), holds no
hidden seed in any encoding the pipe uses, no seal fingerprint or key, no whole test or
validation trajectory, and no label for a predictor that may not have one."""

from __future__ import annotations

import pickle
import struct
import sys
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from human_models.data import ReachDataset
from leaderboard.execution.entries import Entry, builtin_entries
from leaderboard.execution.runner import run_suite
from leaderboard.protocol.data import prepare_task
from leaderboard.protocol.suites import QUICK
from leaderboard.trust.sandbox import FactorySpec
from leaderboard.trust.seal import Seal, data_seeds

FIXTURES = Path(__file__).parent / "fixtures"
SECRET = "FLOWTEST-" + "3c9a7e1b5d2f4a6c8e0b1d3f"
pytestmark = [
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the jail is Linux-only"),
    pytest.mark.slow,  # a sealed run of one task, offline and online (about 40 s)
]


def _int_encodings(n: int) -> list[bytes]:
    """`n` as the pipe could carry it: decimal and hex text, 8-byte words both ways, pickle's
    LONG1 (two's complement, little-endian, minimal) and a float64."""
    size = (n.bit_length() + 8) // 8
    out = [str(n).encode(), f"{n:x}".encode(), n.to_bytes(size, "little", signed=True)]
    if n < 1 << 63:
        out += [struct.pack("<q", n), struct.pack(">q", n)]
    out.append(struct.pack("<d", float(n)))
    return out


@pytest.fixture(scope="module")
def sent(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[bytes], Seal]:
    """Every message the parent sent to a child during the run (pickled, as on the pipe)."""
    seal = Seal.from_secret(SECRET)
    suite = QUICK.with_tasks((QUICK.task("sort_bins"),), "flow")
    entries = [
        Entry("flow-sub", FactorySpec(f"{FIXTURES / 'bad_predictors.py'}:good")),
        *builtin_entries(["nearest_direction"]),
    ]
    record: list[bytes] = []
    original = Connection._send_bytes

    def spy(self: Connection, buf: Any) -> None:
        record.append(bytes(buf))
        original(self, buf)

    mp = pytest.MonkeyPatch()
    mp.setattr(Connection, "_send_bytes", spy)
    try:
        recs = run_suite(entries, suite, online=True, progress=False, seal=seal)
    finally:
        mp.undo()
    assert all(r["status"] == "ok" for r in recs), [r["failures"] for r in recs]
    assert len(record) > 100
    return record, seal


def test_no_hidden_seed_fingerprint_or_key_crosses_the_pipe(sent) -> None:
    record, seal = sent
    blob = b"".join(record)
    for seed in QUICK.task("sort_bins").seeds:
        for hidden in data_seeds(seed, seal):
            for enc in _int_encodings(hidden):
                assert enc not in blob, f"hidden seed {hidden} sent as {enc!r}"
    assert seal.fingerprint.encode() not in blob and seal.fingerprint[:16].encode() not in blob
    assert seal.key.to_bytes(32, "big") not in blob and str(seal.key).encode() not in blob
    assert SECRET.encode() not in blob


def _messages(record: list[bytes]) -> list[tuple]:
    return [pickle.loads(m) for m in record]  # the parent's own messages (trusted)


def test_no_test_trajectory_or_label_crosses_the_pipe(sent) -> None:
    """No message holds a whole test or validation reach (observed or true), no fitted
    dataset holds one, and every reset of a predictor without the label sends none."""
    record, seal = sent
    task = QUICK.task("sort_bins")
    blob = b"".join(record)
    held_out: list[np.ndarray] = []
    for seed in task.seeds:
        data = prepare_task(task, seed, seal)
        for ds in (data.test, data.test_truth, data.val, data.val_truth):
            held_out += [tr.hand for tr in ds]
    for hand in held_out:
        assert np.ascontiguousarray(hand).tobytes() not in blob
    keys = {np.ascontiguousarray(h).tobytes() for h in held_out}
    for msg in _messages(record):
        op = msg[0]
        if op in ("reset", "stream"):
            assert msg[4] is None, f"{op} sent a label"
        if op == "fit":
            ds = msg[1]
            assert isinstance(ds, ReachDataset)
            assert not any(np.ascontiguousarray(tr.hand).tobytes() in keys for tr in ds)
            assert set(ds.meta) <= {"rate_hz", "sensor"}
