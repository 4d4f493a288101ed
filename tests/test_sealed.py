"""Hidden test sets (sealed runs), the secret's path through the leaderboard, and the data a run
reads: recorded files (hash, zip bombs, physical bounds) and RL run folders."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from leaderboard.cli.board import main
from leaderboard.execution.entries import Entry, builtin_entries
from leaderboard.execution.runner import run_suite
from leaderboard.protocol.data import prepare_task
from leaderboard.protocol.suites import QUICK
from leaderboard.trust.sandbox import FactorySpec
from leaderboard.trust.seal import SECRET_ENV, Seal, data_seeds, load_seal

# sealed runs of whole tasks (the forgers' test alone takes about 4 min)
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
FORGERS = Path(__file__).parent / "fixtures" / "forgers"
SECRET = "SEALTEST-" + "5f1d0c7e9a3b4d2c8e6f0a1b"


@pytest.fixture(autouse=True)
def _own_key(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each test signs with its own key file, never the user's."""
    monkeypatch.setenv("REACH_LEADERBOARD_KEY", str(tmp_path / "key" / "leaderboard.key"))
    monkeypatch.delenv(SECRET_ENV, raising=False)


def _forge_run(seal: Seal | None) -> dict[str, dict]:
    """Both forgers and random on two quick tasks, offline only."""
    suite = QUICK.with_tasks((QUICK.task("sort_bins"), QUICK.task("grid_2x2")), "two")
    entries = [
        Entry(f"forger-{f}", FactorySpec(f"{FORGERS / 'regenerate.py'}:{f}"))
        for f in ("exact", "nearest")
    ]
    recs = run_suite(
        [*entries, *builtin_entries(["random"])], suite, online=False, progress=False, seal=seal
    )
    for r in recs:
        assert r["status"] == "ok", r["failures"]
    return {r["name"]: r for r in recs}


def test_seed_regenerating_forgers_score_chance_on_a_sealed_run() -> None:
    """Unsealed, the forgers regenerate the test set from the published seeds (100 and far
    above chance: the attack works); sealed, the exact one is at chance and the nearest-clean
    one within 3 points of it."""
    public = _forge_run(None)
    assert public["forger-exact"]["overall"]["score"] > 99.0
    assert public["forger-nearest"]["overall"]["score"] > public["random"]["overall"]["score"] + 40
    sealed = _forge_run(Seal.from_secret(SECRET))
    chance = sealed["random"]["overall"]["score"]
    exact = sealed["forger-exact"]["overall"]
    assert exact["ci"][0] <= chance <= exact["ci"][1] and abs(exact["score"] - chance) < 1e-6
    # `nearest` is a nearest-neighbour classifier over synthesized reaches: on hidden people it
    # still finds the odd clean reach within 1 cm (a fair guess from the generator, not the
    # test set), so it may sit a little above chance, never near its public score
    near = sealed["forger-nearest"]["overall"]
    assert abs(near["score"] - chance) < 3.0, near
    assert near["score"] < public["forger-nearest"]["overall"]["score"] - 30.0
    for name in ("forger-exact", "forger-nearest"):
        assert sealed[name]["sealed"] and not public[name]["sealed"]
    assert sealed["random"]["secret_sha256"] == hashlib.sha256(SECRET.encode()).hexdigest()


def test_sealed_seeds_are_hidden_deterministic_and_public_without_a_seal() -> None:
    task = QUICK.task("sort_bins")
    a, b = Seal.from_secret(SECRET), Seal.from_secret(SECRET + "x")
    assert data_seeds(0, None) == (0, 0)  # the committed boards' seeds
    assert data_seeds(0, a) == data_seeds(0, Seal.from_secret(SECRET))
    assert len({data_seeds(0, a), data_seeds(0, b), data_seeds(1, a)}) == 3
    # the published fingerprint is not the key the seeds come from
    assert a.key != int(a.fingerprint, 16)
    hands = [prepare_task(task, 0, s).test[0].hand[0] for s in (None, a, b)]
    assert not np.allclose(hands[0], hands[1]) and not np.allclose(hands[1], hands[2])
    assert SECRET not in repr(a) and "SEALTEST" not in repr(a)
    with pytest.raises(ValueError, match="at least 16"):
        Seal.from_secret("short")


def test_pool_workers_score_on_the_same_hidden_test_set() -> None:
    """The seal reaches the process pool: two workers give the sealed scores of one process,
    which differ from the public ones."""
    from tests.fixtures.bad_predictors import tiny_suite

    entries = builtin_entries(["nearest_direction", "constant_velocity"])
    seal = Seal.from_secret(SECRET)

    def per_reach(workers: int, s: Seal | None) -> list:
        recs = run_suite(
            entries, tiny_suite(), workers=workers, online=False, progress=False, seal=s
        )
        return [r["tasks"]["tiny_bins"]["per_reach"] for r in recs]

    sealed = per_reach(1, seal)
    assert per_reach(2, seal) == sealed
    assert per_reach(1, None) != sealed


def _all_text(folder: Path) -> str:
    return "\n".join(
        p.read_bytes().decode("utf-8", "replace") for p in folder.rglob("*") if p.is_file()
    )


@pytest.mark.parametrize("how", ["env", "file"])
def test_a_sealed_run_records_the_fingerprint_never_the_secret(
    how: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    home = tmp_path / "home"
    args = [
        "run",
        "--predictors",
        "random",
        "--tasks",
        "sort_bins",
        "--no-online",
        "--results",
        str(home / "results"),
        "--md",
        str(home / "L.md"),
        "--html",
        str(home / "i.html"),
    ]
    if how == "env":
        monkeypatch.setenv(SECRET_ENV, SECRET)
    else:
        (tmp_path / "secret").write_text(SECRET + "\n")
        args += ["--secret-file", str(tmp_path / "secret")]
    assert main(args) == 0
    assert SECRET_ENV not in os.environ  # no later child inherits it
    from leaderboard.protocol.store import load_results

    (rec,), _ = load_results(home / "results")
    assert rec["sealed"] is True
    assert rec["secret_sha256"] == hashlib.sha256(SECRET.encode()).hexdigest()
    assert SECRET not in _all_text(home) and "SEALTEST" not in _all_text(home)
    assert "sealed (secret" in (home / "L.md").read_text()


@pytest.mark.parametrize("how", ["env", "file"])
def test_the_child_cannot_read_the_secret(how: str, tmp_path: Path) -> None:
    """A submission that searches its environment, its parent's ``/proc`` environment and
    command line and the secret file for the secret finds nothing (the snoop fails its run when
    it does). The secret file is world-readable, so only the jail's hiding keeps it from a
    child running as another user."""
    import shutil
    import tempfile

    env = {
        **os.environ,
        "OMP_NUM_THREADS": "1",
        "PYTHONPATH": str(ROOT),
        "REACH_LEADERBOARD_KEY": str(tmp_path / "k"),
    }
    cmd = [
        sys.executable,
        "-m",
        "leaderboard",
        "submit",
        f"{FORGERS / 'snoop.py'}:snoop",
        "--name",
        "snoop",
        "--suite",
        "quick",
        "--tasks",
        "sort_bins",
        "--no-online",
        "--results",
        str(tmp_path / "results"),
        "--md",
        str(tmp_path / "L.md"),
        "--html",
        str(tmp_path / "i.html"),
    ]
    shared = Path(tempfile.mkdtemp(prefix="sealtest-"))
    try:
        if how == "env":
            env[SECRET_ENV] = SECRET
        else:
            shared.chmod(0o755)
            secret_file = shared / "secret"
            secret_file.write_text(SECRET)
            secret_file.chmod(0o644)
            env["SNOOP_FILES"] = str(secret_file)
            cmd += ["--secret-file", str(secret_file)]
        p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    finally:
        shutil.rmtree(shared)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "secret is readable" not in p.stdout + p.stderr


def test_load_seal_prefers_the_file_and_refuses_a_bad_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert load_seal() is None
    (tmp_path / "s").write_text(SECRET)
    monkeypatch.setenv(SECRET_ENV, "SEALTEST-another-secret-of-enough-length")
    assert load_seal(tmp_path / "s") == Seal.from_secret(SECRET)
    assert SECRET_ENV not in os.environ
    with pytest.raises(ValueError, match="cannot read"):
        load_seal(tmp_path / "missing")


# -- recorded data ---------------------------------------------------------------------------------


def _recorded(tmp_path: Path, seed: int = 3) -> Path:
    from human_models.synthesis import synthesize

    return synthesize("grid_2x2", n_per_class=2, subjects=1, seed=seed).save(tmp_path / "r.npz")


def test_data_edited_in_place_changes_the_suite_hash_and_is_refused(tmp_path: Path) -> None:
    import argparse

    from leaderboard.cli.board import _suite
    from leaderboard.protocol.data import load_task_file

    path = _recorded(tmp_path)
    ns = argparse.Namespace(suite="quick", data=path, data_layout=None)
    before = _suite(ns)
    _recorded(tmp_path, seed=4)  # same path, other content
    after = _suite(ns)
    assert before.tasks[-1].data == after.tasks[-1].data
    assert before.content_hash() != after.content_hash()
    with pytest.raises(ValueError, match="changed after the suite was built"):
        load_task_file(before.tasks[-1])


def test_an_npz_bomb_is_refused_before_it_inflates(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A small file whose member inflates beyond the cap: refused from the zip directory."""
    from human_models.data import ReachDataset
    from human_models.errors import RecordedDataError
    from human_models.recorded import npz

    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as zf:
        with zf.open("hand.npy", "w", force_zip64=True) as fh:
            block = bytes(1 << 20)
            for _ in range(64):
                fh.write(block)
    assert bomb.stat().st_size < 1 << 20
    with pytest.raises(RecordedDataError, match="over the cap"):
        npz.check_npz_size(bomb, max_bytes=32 << 20)
    monkeypatch.setattr(npz, "MAX_NPZ_BYTES", 32 << 20)
    with pytest.raises(RecordedDataError, match="over the cap"):
        ReachDataset.load(bomb)
    npz.check_npz_size(_recorded(tmp_path))  # a real dataset passes


def test_coordinates_beyond_the_physical_bound_are_refused(tmp_path: Path) -> None:
    from human_models.data import ReachDataset
    from human_models.errors import RecordedDataError
    from human_models.synthesis import synthesize

    ds = synthesize("grid_2x2", n_per_class=1, subjects=1, seed=0)
    far = ReachDataset([ds[0].replace(hand=ds[0].hand * 1000.0), *ds[1:]], ds.layout)
    path = far.save(tmp_path / "mm.npz")
    with pytest.raises(RecordedDataError, match="physical bound"):
        ReachDataset.load(path)
    assert (
        main(
            [
                "run",
                "--predictors",
                "random",
                "--data",
                str(path),
                "--results",
                str(tmp_path / "res"),
            ]
        )
        == 2
    )
    assert not (tmp_path / "res").exists()


# -- RL run folders --------------------------------------------------------------------------------


def test_a_run_folder_warns_it_is_code_and_the_safe_path_round_trips(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    pytest.importorskip("stable_baselines3")
    import torch

    from baselines.rl import train
    from baselines.rl.runs import RunFolderCodeWarning, load_model, load_policy

    run = train(
        "ReachEnvs/SortBins-v0",
        predictor="none",
        steps=64,
        out=tmp_path / "run",
        seed=0,
        eval_freq=10_000,
        checkpoint_freq=10_000,
        progress_bar=False,
        hyperparams={"n_steps": 32, "batch_size": 32},
    )
    with pytest.warns(RunFolderCodeWarning, match="code"):
        full = load_model(run, safe=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RunFolderCodeWarning)
        safe = load_policy(run)
    a, b = full.policy.state_dict(), safe.policy.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    obs = np.zeros((1, *full.observation_space.shape), dtype=np.float32)
    assert np.array_equal(
        full.predict(obs, deterministic=True)[0], safe.predict(obs, deterministic=True)[0]
    )
    from leaderboard.cli.envs import main as envs_main

    assert envs_main(["evaluate", str(run), "--episodes", "2", "--tune-episodes", "2"]) == 0
    assert "a run folder is code" in capsys.readouterr().err
