"""Attacks on the parent through the files it reads before any jail exists: a run folder's
sparse weights, a checkpoint path out of the folder, deep JSON, junk weights, a huge CSV, and
a file submission whose helper module changes under a cached cell. Each refusal must be a
message naming the fix (never a traceback) and keep the parent's memory bounded."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from baselines.rl.runs import (
    CONFIG_FILE,
    POLICY_FILE,
    RUN_FORMAT,
    RUN_VERSION,
    RunFolderError,
    load_policy,
    read_run_config,
)
from human_models.data import ReachDataset
from human_models.errors import RecordedDataError
from human_models.fileio import BoundedReadError
from human_models.recorded import csv_format, load_recorded
from leaderboard.execution.cells import entry_code
from leaderboard.execution.entries import Entry
from leaderboard.execution.policy_entry import check_run_folder, run_sha256
from leaderboard.trust.sandbox import FactorySpec

ROOT = Path(__file__).resolve().parents[1]
DEEP = 100_000
#: a child script's expression of its own peak resident memory, MiB (``VmHWM``: the peak of this
#: process image; ``ru_maxrss`` would also count the parent's memory at the fork)
PEAK_MB = "int([x for x in open('/proc/self/status') if x.startswith('VmHWM')][0].split()[1]) >> 10"


def _config(**predictor: object) -> dict:
    return {
        "format": RUN_FORMAT,
        "version": RUN_VERSION,
        "env_id": "ReachEnvs/Handover-v0",
        "env_kwargs": {},
        "algo": "ppo",
        "seed": 0,
        "env_spec": {},
        "predictor": {"name": "none", "config": None, "checkpoint": None, **predictor},
    }


def _run(tmp_path: Path, cfg: dict | str) -> Path:
    run = tmp_path / "run"
    run.mkdir(exist_ok=True)
    (run / CONFIG_FILE).write_text(cfg if isinstance(cfg, str) else json.dumps(cfg))
    return run


def test_a_sparse_3_gib_policy_is_refused_before_it_is_read(tmp_path: Path) -> None:
    """``submit-policy`` on a run folder whose ``policy.pth`` is a 3 GiB sparse file: a one-line
    refusal, and the parent's peak memory stays far below the file's size."""
    run = _run(tmp_path, _config())
    with open(run / POLICY_FILE, "wb") as f:
        f.truncate(3 << 30)
    with pytest.raises(RunFolderError, match="limit"):
        check_run_folder(run)
    with pytest.raises(BoundedReadError, match="limit"):
        run_sha256(run, _config())
    script = (
        "from leaderboard.cli.board import main\n"
        "try:\n"
        f"    code = main(['submit-policy', {str(run)!r}, '--suite', 'quick', '--tasks', "
        "'handover', '--no-online'])\n"
        "except SystemExit as exc:\n"
        "    code = exc.code\n"
        f"print('PEAK', {PEAK_MB}, code)\n"
    )
    env = {**os.environ, "REACH_LEADERBOARD_HOME": str(tmp_path / "home")}
    out = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300
    )
    peak_mb, code = out.stdout.split("PEAK")[-1].split()
    assert int(peak_mb) < 1024, out.stdout
    assert code not in ("0", "None") and "Traceback" not in out.stderr, out.stderr[-2000:]
    assert "limit" in out.stderr + out.stdout


@pytest.mark.parametrize("where", ["../secret", "ABS", "link"])
def test_a_checkpoint_path_cannot_leave_the_run_folder(tmp_path: Path, where: str) -> None:
    secret = tmp_path / "secret"
    secret.write_bytes(b"private")
    secret.chmod(0o600)
    run = tmp_path / "run"
    run.mkdir()
    (run / POLICY_FILE).write_bytes(b"weights")
    if where == "link":
        (run / "ckpt.npz").symlink_to(secret)
        where = "ckpt.npz"
    elif where == "ABS":
        where = str(secret)
    _run(tmp_path, _config(name="pft", checkpoint=where))
    with pytest.raises(RunFolderError, match=r"relative and stay inside|leads outside"):
        read_run_config(run)
    with pytest.raises(BoundedReadError):
        run_sha256(run, _config(name="pft", checkpoint=where))


def test_deep_json_in_a_run_config_is_a_message(tmp_path: Path) -> None:
    run = _run(tmp_path, '{"a": ' + "[" * DEEP + "]" * DEEP + "}")
    with pytest.raises(RunFolderError, match="nested deeper"):
        read_run_config(run)


def test_a_deep_npz_header_is_a_message(tmp_path: Path) -> None:
    path = tmp_path / "deep.npz"
    header = np.frombuffer(("[" * DEEP + "]" * DEEP).encode(), dtype=np.uint8)
    empty = np.zeros(0)
    np.savez(
        path, header=header, lengths=empty, has_joints=empty, has_angles=empty, t=empty, hand=empty
    )
    with pytest.raises(RecordedDataError, match="nested deeper"):
        ReachDataset.load(path)


def test_junk_policy_weights_are_a_message(tmp_path: Path) -> None:
    """400 junk ``policy.pth`` files of 4 KiB from a fixed seed: the weights-only unpickler
    fails on them with ``UnpicklingError``, ``IndexError`` or ``UnicodeDecodeError`` (about 1
    in 20 is not an ``UnpicklingError``); each is a `RunFolderError`."""
    run = _run(tmp_path, _config())
    rng = np.random.default_rng(0)
    for _ in range(400):
        (run / POLICY_FILE).write_bytes(rng.bytes(4096))
        with pytest.raises(RunFolderError, match=r"do not load|not a state dict"):
            load_policy(run, _config())


def _csv_header() -> str:
    return ",".join(csv_format.CSV_REQUIRED) + "\n"


def test_a_huge_csv_is_refused_before_it_is_parsed(tmp_path: Path) -> None:
    """An 82 MiB CSV: refused from its size, before a row is parsed."""
    path = tmp_path / "big.csv"
    with open(path, "w") as f:
        f.write(_csv_header())
        f.truncate(82 << 20)
    with pytest.raises(RecordedDataError, match="limit of a CSV"):
        load_recorded(path, layout="sort_bins")


def test_a_csv_with_too_many_rows_is_refused(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(csv_format, "MAX_CSV_ROWS", 10)
    path = tmp_path / "rows.csv"
    rows = [f"r{i // 5},{(i % 5) * 0.01:.2f},0.1,0.2,0.3,0" for i in range(20)]
    path.write_text(_csv_header() + "\n".join(rows) + "\n")
    with pytest.raises(RecordedDataError, match="more than 10 data rows"):
        load_recorded(path, layout="sort_bins")


def test_the_cache_key_covers_a_file_submissions_helpers(tmp_path: Path) -> None:
    """``main.py`` imports ``helper.py``: changing the helper changes the cell key."""
    (tmp_path / "main.py").write_text("from helper import make\n")
    (tmp_path / "helper.py").write_text("def make():\n    return 1\n")
    entry = Entry("mine", FactorySpec(f"{tmp_path / 'main.py'}:make"), "submission")
    before = entry_code(entry)
    (tmp_path / "helper.py").write_text("def make():\n    return 2\n")
    assert entry_code(entry) != before
    outside = tmp_path.parent / f"{tmp_path.name}-outside.txt"
    outside.write_text("x")
    (tmp_path / "link").symlink_to(outside)
    linked = entry_code(entry)
    outside.write_text("y" * 10)  # a link is hashed by its target's name, never followed
    assert entry_code(entry) == linked


@pytest.fixture(scope="module")
def dqn_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small DQN run folder (its policy is what a hostile config tries to rebuild)."""
    from baselines.rl import train

    out = tmp_path_factory.mktemp("dqn") / "run"
    hyper = {"learning_starts": 16, "buffer_size": 64, "batch_size": 8, "train_freq": 4}
    return train(
        "ReachEnvs/Handover-v0",
        algo="dqn",
        predictor="nearest_direction",
        steps=64,
        out=out,
        seed=3,
        hyperparams=hyper,
        eval_freq=0,
        checkpoint_freq=0,
        progress_bar=False,
    )


@pytest.mark.parametrize(
    "hostile",
    [{"buffer_size": 10**13}, {"_init_setup_model": False}, {"learning_rate": "1e-3; rm -rf"}],
)
def test_training_hyperparameters_of_a_run_folder_are_not_built(
    dqn_run: Path, hostile: dict, tmp_path: Path
) -> None:
    """A config asking for a 10^13-transition replay buffer (the loading process would try to
    allocate it), no policy at all, or a junk schedule: the policy is rebuilt from the
    policy-shaping hyperparameters only and acts exactly as the trained one."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(dqn_run, run)
    cfg = json.loads((run / CONFIG_FILE).read_text())
    cfg["hyperparams"] = {**cfg["hyperparams"], **hostile}
    (run / CONFIG_FILE).write_text(json.dumps(cfg))
    model, trained = load_policy(run), load_policy(dqn_run)
    obs = np.stack([trained.observation_space.sample() for _ in range(32)])
    acts = [m.predict(obs, deterministic=True)[0] for m in (model, trained)]
    np.testing.assert_array_equal(*acts)
    assert model.replay_buffer.buffer_size == 1


def test_an_lstm_wider_than_the_cap_is_refused(dqn_run: Path, tmp_path: Path) -> None:
    """``policy_kwargs.lstm_hidden_size`` of 10^6 would be 8·10^12 parameters: refused by
    size, before anything is built."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(dqn_run, run)
    cfg = json.loads((run / CONFIG_FILE).read_text())
    cfg["hyperparams"] = {**cfg["hyperparams"], "policy_kwargs": {"lstm_hidden_size": 10**6}}
    (run / CONFIG_FILE).write_text(json.dumps(cfg))
    with pytest.raises(RunFolderError, match="parameters"):
        load_policy(run)


def _declare(raw: bytearray, name: bytes, value: int) -> None:
    """Set the int16 C3D parameter `name` (a scalar) in the file bytes `raw`."""
    at = raw.index(name) + len(name)
    assert raw[at + 2 : at + 4] == bytes([2, 0])  # type int16, no dimensions
    raw[at + 4 : at + 6] = int(value).to_bytes(2, "little", signed=True)


def test_a_c3d_declaring_more_than_it_holds_costs_its_size(tmp_path: Path) -> None:
    """A 2 KiB C3D whose parameters declare 32767 markers over 32767 frames (4·10^9 points):
    the reader allocates by what the file holds, not by what it declares, and the answer is
    a message naming the file."""
    ezc3d = pytest.importorskip("ezc3d")
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("RFIN", "X")
    c["data"]["points"] = np.ones((4, 2, 10))
    c.write(str(tmp_path / "ok.c3d"))
    raw = bytearray((tmp_path / "ok.c3d").read_bytes())
    _declare(raw, b"FRAMES", 32767)
    _declare(raw, b"USED", 32767)
    (tmp_path / "big.c3d").write_bytes(raw)
    script = (
        "from human_models.errors import RecordedDataError\n"
        "from human_models.recorded import load_recorded\n"
        "try:\n"
        f"    load_recorded({str(tmp_path / 'big.c3d')!r}, marker_map={{'RFIN': 'hand'}},"
        " target='bin_1', layout='sort_bins')\n"
        "    print('LOADED')\n"
        "except RecordedDataError as exc:\n"
        "    print('REFUSED', exc)\n"
        f"print('PEAK', {PEAK_MB})\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert "Traceback" not in out.stderr, out.stderr[-2000:]
    assert "REFUSED" in out.stdout and "big.c3d" in out.stdout, out.stdout
    assert int(out.stdout.split("PEAK")[-1]) < 512, out.stdout
