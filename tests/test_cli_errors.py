"""Every subcommand of ``reach-envs`` and ``reach-leaderboard`` meets an ordinary mistake — a
missing file, a bad value, an unknown key — with a message and an exit status, never a
traceback, and leaves nothing behind; the choices a parser offers are written out (`--help`
imports nothing heavy) and stay equal to their tables."""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from leaderboard.cli import board, envs, names

#: (program, command line, the words the message names). ``blocker`` is a file where a folder
#: is asked for, ``bad.json`` a JSON file that is not what the command reads.
CASES: list[tuple[str, str, str]] = [
    # reach-envs
    ("envs", "main --workers 0", "must be >= 1"),
    ("envs", "main --nosuch 1", "unrecognized arguments: --nosuch"),
    ("envs", "synth-figure --n-per-class 1 --out blocker/x.png", "blocker"),
    ("envs", "synth-figure --n-per-class abc", "invalid int value: 'abc'"),
    ("envs", "synth-figure --nosuch", "unrecognized arguments: --nosuch"),
    (
        "envs",
        "synth --layout sort_bins --n-per-class 1 --out blocker/x.npz",
        "a file is in the way",
    ),
    ("envs", "synth --layout kitchen --out x.npz", "invalid choice: 'kitchen'"),
    ("envs", "synth --layout sort_bins --out x.npz --nosuch", "unrecognized arguments"),
    ("envs", "render --run missing_run", "no such run folder"),
    ("envs", "render ReachEnvs/Nope-v0", "invalid choice: 'ReachEnvs/Nope-v0'"),
    ("envs", "render --nosuch", "unrecognized arguments: --nosuch"),
    ("envs", "scene-frames --out-dir blocker/sub", "a file is in the way"),
    ("envs", "scene-frames --out-dir", "expected one argument"),
    ("envs", "scene-frames --nosuch", "unrecognized arguments: --nosuch"),
    ("envs", "train-predictor pft --layout nosuch --out tp", "unknown layout"),
    (
        "envs",
        "train-predictor pft --layout sort_bins --out tp --set nosuch=1",
        "unknown option(s) ['nosuch']",
    ),
    ("envs", "train-predictor nosuch --layout sort_bins --out tp", "unknown predictor 'nosuch'"),
    (
        "envs",
        "train --env ReachEnvs/SortBins-v0 --out run --predictor missing.npz",
        "unknown predictor 'missing.npz'",
    ),
    (
        "envs",
        "train --env ReachEnvs/SortBins-v0 --out run --hp learning_rate=abc",
        "learning_rate='abc': expected a number",
    ),
    (
        "envs",
        "train --env ReachEnvs/SortBins-v0 --out run --hp nosuch=1",
        "unknown hyperparameter 'nosuch'",
    ),
    (
        "envs",
        "train --env ReachEnvs/SortBins-v0 --out run --seeds 0 1 --hp nosuch=1",
        "unknown hyperparameter 'nosuch'",
    ),
    (
        "envs",
        "train --env ReachEnvs/SortBins-v0 --out run --env-kwarg nosuch=1",
        "does not take env kwargs ['nosuch']",
    ),
    ("envs", "evaluate missing_run", "no such run folder"),
    ("envs", "evaluate missing_run --episodes abc", "invalid int value: 'abc'"),
    ("envs", "evaluate missing_run --nosuch", "unrecognized arguments: --nosuch"),
    ("envs", "realism --data missing.csv", "missing.csv"),
    ("envs", "realism --folds 1", "--folds must be >= 2"),
    ("envs", "realism --data bad.json", "pass --format FORMAT one of"),
    ("envs", "realism --nosuch", "unrecognized arguments: --nosuch"),
    ("envs", "fetch kinect_intent --from missing.zip", "no such file"),
    ("envs", "fetch kinect_intent --from bad.json", "is not the pinned"),
    ("envs", "fetch nosuch", "invalid choice: 'nosuch'"),
    (
        "envs",
        "record-dataset --env ReachEnvs/SortBins-v0 --policy run --run missing_run "
        "--episodes 1 --out test/rec-v0",
        "missing_run",
    ),
    (
        "envs",
        "record-dataset --env ReachEnvs/SortBins-v0 --episodes 0 --out test/rec-v0",
        "must be >= 1",
    ),
    ("envs", "record-dataset --episodes 1 --out test/rec-v0 --nosuch", "unrecognized arguments"),
    # reach-leaderboard
    ("board", "run --data missing.csv", "--data 'missing.csv': no such file"),
    ("board", "run --data bad.json --no-online", "cannot tell the format"),
    ("board", "run --suite nosuch", "invalid choice: 'nosuch'"),
    ("board", "run --nosuch", "unrecognized arguments: --nosuch"),
    ("board", "submit f.py:make --name x --data missing.csv", "no such file"),
    ("board", "submit f.py:make --name x --workers 0", "must be >= 1"),
    ("board", "submit f.py:make --name x --nosuch", "unrecognized arguments: --nosuch"),
    ("board", "submit-policy missing_run", "no such run folder"),
    ("board", "submit-policy missing_run --suite nosuch", "invalid choice"),
    ("board", "submit-policy missing_run --nosuch", "unrecognized arguments"),
    ("board", "render --results missing_dir", "no such results folder"),
    ("board", "render --md blocker/x.md", "blocker is a file, not a folder"),
    ("board", "render --nosuch", "unrecognized arguments: --nosuch"),
    ("board", "sign missing.json", "missing.json"),
    ("board", "sign bad.json", "expected 'reach-envs/leaderboard-result'"),
    ("board", "sign bad.json --nosuch", "unrecognized arguments"),
    ("board", "validate f.py:make --timeout abc", "invalid float value: 'abc'"),
    ("board", "validate f.py:make --layout kitchen", "invalid choice: 'kitchen'"),
    ("board", "validate f.py:make --nosuch", "unrecognized arguments: --nosuch"),
]
PROGRAMS = {"envs": envs.main, "board": board.main}


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.fixture
def workdir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A working folder with a file in the way of a folder (``blocker``) and a JSON file that
    is nothing the commands read (``bad.json``); the data folder, the leaderboard home and key
    and Minari's datasets inside it."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("REACH_ENVS_DATA", str(tmp_path / "data"))
    monkeypatch.setenv("REACH_LEADERBOARD_HOME", str(tmp_path / "home"))
    monkeypatch.setenv("REACH_LEADERBOARD_KEY", str(tmp_path / "key"))
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    (tmp_path / "blocker").write_text("a file\n")
    (tmp_path / "bad.json").write_text("{}\n")
    return tmp_path


@pytest.mark.parametrize(("program", "line", "says"), CASES, ids=[c[1] for c in CASES])
def test_a_mistake_is_a_message_and_leaves_nothing(
    workdir: Path, capsys: pytest.CaptureFixture[str], program: str, line: str, says: str
) -> None:
    argv = shlex.split(line)
    before = _tree(workdir)
    try:
        status = PROGRAMS[program](argv)
    except SystemExit as exc:  # argparse's own errors
        status = exc.code
    err = capsys.readouterr().err
    assert status == 2, err
    assert "Traceback" not in err
    assert says in err
    prog = "reach-envs" if program == "envs" else "reach-leaderboard"
    assert f"{prog} {argv[0]}: error:" in err or err.startswith("usage:"), err
    assert _tree(workdir) == before  # no run folder, no data/<name>/, no board, no temp file


def test_every_subcommand_is_covered() -> None:
    for program, main in (("envs", envs), ("board", board)):
        parser = main.build_parser()
        subs = next(a for a in parser._actions if hasattr(a, "choices") and a.choices)
        covered = {c[1].split()[0] for c in CASES if c[0] == program}
        assert set(subs.choices) - {"twin"} <= covered  # twin: tests/test_twin.py


def test_a_library_keyword_is_named_as_the_flag() -> None:
    from human_models.errors import RecordedDataError
    from leaderboard.cli.common import error_message

    exc = RecordedDataError("x.csv", "target", "cannot fit a layout (2 targets); pass layout=")
    text = error_message(exc, {"layout": "--data-layout LAYOUT"})
    assert text.endswith("pass --data-layout LAYOUT") and "layout=" not in text
    assert error_message(ValueError("data_layout=3"), {"layout": "--x"}) == "data_layout=3"


def test_a_failed_fetch_removes_the_folders_it_made(workdir: Path) -> None:
    assert envs.main(["fetch", "roag", "--from", "bad.json"]) == 2
    assert not (workdir / "data").exists()
    (workdir / "data" / "roag").mkdir(parents=True)  # one that was there stays
    assert envs.main(["fetch", "roag", "--from", "bad.json"]) == 2
    assert (workdir / "data" / "roag").is_dir()


def test_a_failed_training_leaves_no_run_folder(workdir: Path) -> None:
    """SB3 refuses the value only when the model is built, after the run folder's first files
    were written (in the temporary folder, removed)."""
    from baselines.rl.train import train

    with pytest.raises(ValueError, match="batch_size"):
        train(
            "ReachEnvs/SortBins-v0",
            predictor="none",
            steps=64,
            out="run",
            eval_freq=0,
            hyperparams={"batch_size": 1},
            progress_bar=False,
        )
    assert _tree(workdir) == {"blocker", "bad.json"}


def test_choice_names_mirror_their_tables() -> None:
    from gymnasium import spaces

    import reach_envs
    from baselines import available
    from baselines.minari_record import POLICIES
    from baselines.rl import ACTION_MODES, ACTIONS_AUTO, algos_for
    from human_models.datasets import DATASETS
    from human_models.layouts import LAYOUT_NAMES
    from human_models.recorded import FORMATS, UNITS
    from human_models.sensors import SENSOR_NAMES
    from human_models.twin import TWIN_SENSORS
    from leaderboard.protocol.suites import SUITE_NAMES
    from reach_envs.policies import SCRIPTED_POLICIES

    assert names.LAYOUTS == tuple(LAYOUT_NAMES)
    assert names.SENSORS == tuple(SENSOR_NAMES)
    assert names.PREDICTORS == tuple(available())
    assert names.ENV_IDS == reach_envs.ENV_IDS
    assert names.SCRIPTED_POLICIES == tuple(SCRIPTED_POLICIES)
    assert names.RECORD_POLICIES == tuple(POLICIES)
    assert names.DISCRETE_ALGOS == tuple(algos_for(spaces.Discrete(2)))
    assert names.ACTION_MODES == (ACTIONS_AUTO, *ACTION_MODES)
    assert names.FORMATS == tuple(FORMATS) and names.UNITS == tuple(UNITS)
    assert names.DATASETS == tuple(DATASETS)
    assert names.SUITES == tuple(SUITE_NAMES)
    assert names.TWIN_DATASETS == tuple(TWIN_SENSORS)


#: Modules a subcommand's ``--help`` must not import (tests/test_cli.py: building the parsers).
HEAVY = ("numpy", "scipy", "torch", "pybullet", "gymnasium", "human_models", "baselines")


def test_every_subcommand_help_imports_nothing_heavy() -> None:
    """Formatting each subcommand's help (its choices included) imports none of `HEAVY`:
    ``--help`` stays a fraction of a second (benchmarks/cli_help.py prints the times)."""
    code = (
        "import contextlib, io, sys\n"
        "from leaderboard.cli import board, envs\n"
        "for mod in (envs, board):\n"
        "    p = mod.build_parser()\n"
        "    subs = next(a for a in p._actions if hasattr(a, 'choices') and a.choices)\n"
        "    for name in subs.choices:\n"
        "        with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
        "            p.parse_args([name, '--help'])\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


# -- progress -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run folder of a few PPO steps on raw observations (no predictor: no rule tuning)."""
    from baselines.rl.train import train

    out = tmp_path_factory.mktemp("rl") / "run"
    hp = {"n_steps": 32, "batch_size": 32}
    options = {"eval_freq": 0, "checkpoint_freq": 0, "progress_bar": False}
    return train(
        "ReachEnvs/SortBins-v0", predictor="none", steps=32, out=out, hyperparams=hp, **options
    )


@pytest.mark.parametrize("quiet", [False, True])
def test_evaluate_shows_a_bar_per_phase_unless_no_progress(tiny_run, capsys, quiet) -> None:
    argv = ["evaluate", str(tiny_run), "--episodes", "2", "--tune-episodes", "1"]
    assert envs.main(argv + (["--no-progress"] if quiet else [])) == 0
    err = capsys.readouterr().err
    phases = ("policy (argmax)", "policy (sampled)", "oracle")
    if quiet:
        assert not any(p in err for p in phases) and "episode/s" not in err
    else:
        assert all(f"{p}: 100%" in err for p in phases), err
        assert "2/2" in err


def test_a_multi_seed_bar_weighs_each_job_by_its_episodes(tiny_run) -> None:
    from baselines import make
    from baselines.rl.evaluate import MIN_FRACTIONS, THRESHOLDS
    from baselines.rl.seeds import baselines_of, evaluate_one_seed
    from human_models.synthesis import synthesize
    from leaderboard.cli.rl import _episodes_of

    assert _episodes_of(evaluate_one_seed, (str(tiny_run), 50, 0, False)) == 100
    assert _episodes_of(baselines_of, (str(tiny_run), 50, 0, 10)) == 50  # no predictor: oracle
    grid = len(THRESHOLDS) * len(MIN_FRACTIONS)
    cfg = json.loads((tiny_run / "config.json").read_text())
    cfg["predictor"]["checkpoint"] = "predictor.npz"  # as a run with a predictor records it
    (tiny_run.parent / "with").mkdir(exist_ok=True)
    (tiny_run.parent / "with" / "config.json").write_text(json.dumps(cfg))
    data = synthesize("sort_bins", n_per_class=1, subjects=1, seed=0)
    make("nearest_direction").fit(data).save(tiny_run.parent / "with" / "predictor.npz")
    assert _episodes_of(baselines_of, (str(tiny_run.parent / "with"), 50, 0, 10)) == grid * 10 + 100
