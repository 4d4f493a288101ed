"""The package as installed: license and citation, one version everywhere, typed packages in
the wheel, the modes of written files, the commands' help and short result reprs."""

from __future__ import annotations

import argparse
import datetime as dt
import importlib
import os
import re
import stat
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from _wheel import PACKAGES, ROOT, build_wheel

from human_models import fileio
from human_models.fileio import atomic_open, atomic_write, new_file_mode

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
#: commands whose options other modules own (their help is checked there)
OTHERS = {"render", "train-predictor", "record-dataset", "train", "evaluate"}


# -- license and citation ----------------------------------------------------------------------


def test_license_is_the_mit_license_pyproject_names() -> None:
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert PYPROJECT["license"] == "MIT" and text.startswith("MIT License\n")
    assert "Copyright (c) 2026 the reach-envs authors" in text
    assert 'THE SOFTWARE IS PROVIDED "AS IS"' in text


#: the top-level keys of the CFF 1.2.0 schema (citation-file-format/schema.json)
CFF_KEYS = {
    "abstract",
    "authors",
    "cff-version",
    "commit",
    "contact",
    "date-released",
    "doi",
    "identifiers",
    "keywords",
    "license",
    "license-url",
    "message",
    "preferred-citation",
    "references",
    "repository",
    "repository-artifact",
    "repository-code",
    "title",
    "type",
    "url",
    "version",
}


def test_citation_cff_is_valid_cff_1_2_0_of_this_version() -> None:
    yaml = pytest.importorskip("yaml")
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert set(cff) <= CFF_KEYS, f"not CFF 1.2.0 keys: {set(cff) - CFF_KEYS}"
    for key in ("cff-version", "message", "title", "authors"):  # required by the schema
        assert key in cff
    assert cff["cff-version"] == "1.2.0" and cff["type"] in ("software", "dataset")
    assert cff["version"] == PYPROJECT["version"] and cff["license"] == PYPROJECT["license"]
    assert dt.date.fromisoformat(str(cff["date-released"])).year == 2026
    assert cff["authors"] == [{"name": "reach-envs authors"}]  # an entity author
    assert isinstance(cff["abstract"], str) and len(cff["abstract"]) > 100
    assert all(isinstance(k, str) for k in cff.get("keywords", []))


def test_readme_bibtex_entry_matches_the_citation_file() -> None:
    yaml = pytest.importorskip("yaml")
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "\n## Citing\n" in readme
    (entry,) = re.findall(r"```bibtex\n(.*?)```", readme, flags=re.S)
    fields = dict(re.findall(r"(\w+)\s*=\s*\{(.*?)\},?\n(?=\s*\w+\s*=|\})", entry, flags=re.S))
    assert entry.startswith("@software{reach_envs,")
    assert fields["author"] == "{reach-envs authors}" and fields["version"] == cff["version"]
    assert " ".join(fields["title"].split()) == cff["title"]
    assert fields["year"] == str(cff["date-released"])[:4] and fields["license"] == cff["license"]


# -- one version -------------------------------------------------------------------------------


def test_every_package_and_command_has_the_distributions_version(capsys) -> None:
    from leaderboard.cli.board import main as board
    from leaderboard.cli.envs import main as envs

    version = metadata.version("reach-envs")
    assert version == PYPROJECT["version"]
    for name in PACKAGES:
        assert importlib.import_module(name).__version__ == version, name
    for prog, main in (("reach-envs", envs), ("reach-leaderboard", board)):
        with pytest.raises(SystemExit) as exit_:
            main(["--version"])
        assert exit_.value.code == 0
        assert capsys.readouterr().out == f"{prog} {version}\n"


@pytest.mark.parametrize("package", ["human_models", "reach_envs", "baselines", "leaderboard"])
def test_every_public_name_of_a_package_resolves(package: str) -> None:
    """A lazily exported name points at the module that defines it (a module that moved leaves
    its old entry behind)."""
    import importlib

    mod = importlib.import_module(package)
    missing = []
    for name in getattr(mod, "__all__", ()):
        try:
            getattr(mod, name)
        except (AttributeError, ImportError) as exc:
            missing.append(f"{name}: {exc}")
    assert not missing, missing


def test_importing_the_packages_reads_no_version() -> None:
    """``__version__`` is read on first use: importing the packages does not load it."""
    code = (
        "import sys, human_models, reach_envs, baselines, leaderboard\n"
        "print('human_models.version' in sys.modules)\n"
        "import reach_envs as r; r.__version__\n"
        "print('human_models.version' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]


def test_version_option_imports_no_package() -> None:
    """``--version`` runs `human_models.version` from its file: no numpy, no human_models."""
    code = (
        "import sys\n"
        "from leaderboard.cli.envs import main\n"
        "try:\n    main(['--version'])\nexcept SystemExit:\n    pass\n"
        "print(sorted(m for m in ('human_models', 'numpy') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:2] == [f"reach-envs {metadata.version('reach-envs')}", "[]"]


def test_a_source_tree_that_is_not_installed_reads_its_pyproject(tmp_path, monkeypatch) -> None:
    from human_models import version as v

    def missing(name: str) -> str:
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(v.metadata, "version", missing)
    assert v.distribution_version() == PYPROJECT["version"]  # this tree's pyproject.toml
    (tmp_path / "pyproject.toml").write_text('[project]\nname = "reach-envs"\nversion = "9.8"\n')
    assert v.source_tree_version(tmp_path) == "9.8"
    (tmp_path / "pyproject.toml").write_text('[project]\nname = "other"\nversion = "1.0"\n')
    assert v.source_tree_version(tmp_path) is None
    (tmp_path / "pyproject.toml").write_text("[project\n")
    assert v.source_tree_version(tmp_path) is None
    assert v.source_tree_version(tmp_path / "nowhere") is None
    monkeypatch.setattr(v, "source_tree_version", lambda root=None: None)
    assert v.distribution_version() == v.UNKNOWN


# -- the wheel ---------------------------------------------------------------------------------


def test_the_wheel_holds_py_typed_templates_weights_and_license(tmp_path) -> None:
    """A wheel built from a copy of the tree (the tree itself is not written to) holds every
    package's py.typed, the board's templates, any shipped weights and the license."""
    wheel = build_wheel(tmp_path)
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {f"{pkg}/py.typed" for pkg in PACKAGES}
    for pattern in ("leaderboard/publish/templates/*.j2", "baselines/weights/*.npz"):
        expected |= {p.relative_to(ROOT).as_posix() for p in ROOT.glob(pattern)}
    assert expected <= names, f"missing from the wheel: {sorted(expected - names)}"
    assert any(n.startswith("leaderboard/publish/templates/") for n in expected)
    dist_info = f"reach_envs-{PYPROJECT['version']}.dist-info"
    assert f"{dist_info}/licenses/LICENSE" in names
    meta = zipfile.ZipFile(wheel).read(f"{dist_info}/METADATA").decode()
    assert f"\nVersion: {PYPROJECT['version']}\n" in meta and "\nLicense-Expression: MIT\n" in meta


# -- modes of written files --------------------------------------------------------------------


@pytest.fixture
def umask():
    """Set the process umask for one test (restored after it)."""
    old = os.umask(0o022)
    os.umask(old)
    yield os.umask
    os.umask(old)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.mark.parametrize("mask", [0o022, 0o027])
def test_new_files_get_0666_masked_by_the_umask(tmp_path, umask, mask: int) -> None:
    umask(mask)
    assert fileio._umask() == mask  # read without setting it
    assert os.umask(mask) == mask  # the umask was left as it was
    text, raw = tmp_path / "a" / "x.json", tmp_path / "y.npz"
    atomic_write(text, "{}")
    with atomic_open(raw, "wb") as fh:
        np.savez(fh, a=np.arange(3))
    with open(tmp_path / "plain", "w") as fh:  # what open() gives, for comparison
        fh.write("x")
    assert _mode(text) == _mode(raw) == _mode(tmp_path / "plain") == 0o666 & ~mask
    assert text.read_text() == "{}" and np.load(raw)["a"].tolist() == [0, 1, 2]
    assert sorted(p.name for p in tmp_path.rglob("*") if p.name.endswith(".tmp")) == []


@pytest.mark.parametrize("mode", [0o600, 0o640, 0o664])
def test_a_file_written_over_keeps_its_mode(tmp_path, umask, mode: int) -> None:
    umask(0o022)
    path = tmp_path / "index.html"
    path.write_text("old")
    path.chmod(mode)
    assert new_file_mode(path) == mode
    atomic_write(path, "new")
    assert path.read_text() == "new" and _mode(path) == mode
    atomic_write(path, "ignored", overwrite=False)  # an existing file is kept as it is
    assert path.read_text() == "new" and _mode(path) == mode
    with pytest.raises(RuntimeError), atomic_open(path, "w") as fh:
        fh.write("half")
        raise RuntimeError("a failed write")
    assert path.read_text() == "new" and _mode(path) == mode
    assert [p.name for p in tmp_path.iterdir()] == ["index.html"]


def test_the_commands_write_files_a_web_server_can_read(tmp_path, umask) -> None:
    """`reach-envs synth --out` under the usual umask: a 0644 file."""
    from leaderboard.cli.envs import main

    umask(0o022)
    out = tmp_path / "d.npz"
    assert main(["synth", "--layout", "grid_2x2", "--n-per-class", "1", "--out", str(out)]) == 0
    assert _mode(out) == 0o644


def test_no_module_writes_through_a_bare_temporary_file() -> None:
    """`mkstemp`/`NamedTemporaryFile` give 0600: outputs go through `human_models.fileio`."""
    pattern = re.compile(r"\b(mkstemp|NamedTemporaryFile)\(")
    users = [
        str(p.relative_to(ROOT))
        for d in (*PACKAGES, "scripts", "benchmarks")
        for p in sorted((ROOT / d).rglob("*.py"))
        if pattern.search(p.read_text(encoding="utf-8"))
    ]
    assert users == ["human_models/fileio.py"]


# -- help ----------------------------------------------------------------------------------------


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _parsers() -> list[tuple[str, argparse.ArgumentParser]]:
    from leaderboard.cli import board, envs

    return [
        (f"{prog} {name}", sub)
        for prog, build in (
            ("reach-envs", envs.build_parser),
            ("reach-leaderboard", board.build_parser),
        )
        for name, sub in _subparsers(build()).items()
    ]


def test_help_never_shows_an_empty_default() -> None:
    for name, p in _parsers():
        text = " ".join(p.format_help().split())
        for empty in ("default: None", "default: False", "default: [])", "default: )"):
            assert empty not in text, f"{name} --help shows {empty!r}"


def test_every_option_shows_its_default_and_its_choices() -> None:
    """Each option of the commands here: its default (unless its help explains it) and, when
    its values are a fixed set, the set."""
    from leaderboard.cli.common import _default_text

    checked = 0
    for name, p in _parsers():
        if name.split()[1] in OTHERS:
            continue
        formatter = p._get_formatter()
        for action in p._actions:
            if not action.option_strings or action.help in (None, argparse.SUPPRESS):
                continue
            text = formatter._expand_help(action)
            if action.choices is not None and action.metavar is not None:
                assert ", ".join(map(str, action.choices)) in text, (name, action.dest)
            default = action.default
            flag = action.nargs == 0 and action.const is (not default)
            if not (default is None or default is argparse.SUPPRESS or flag or default == []):
                assert f"default: {_default_text(default)}" in text, (name, action.dest, text)
            checked += 1
    assert checked > 40


@pytest.mark.parametrize(
    ("argv", "option", "choice"),
    [
        (["synth", "--layout", "grid2x2", "--out", "x.npz"], "--layout", "'grid_2x2'"),
        (
            ["synth", "--layout", "grid_2x2", "--sensor", "kinect", "--out", "x"],
            "--sensor",
            "'kinect30'",
        ),
        (["realism", "--format", "xls"], "--format", "'csv'"),
        (["realism", "--units", "inch"], "--units", "'mm'"),
        (["realism", "--predictors", "pfft"], "--predictors", "'pft'"),
    ],
)
def test_a_value_outside_the_choices_names_them(
    tmp_path, monkeypatch, capsys, argv, option, choice
) -> None:
    from leaderboard.cli.envs import main

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and f"argument {option}" in err and "invalid choice" in err
    assert choice in err and not list(tmp_path.iterdir())


def test_reach_leaderboard_choices(capsys) -> None:
    from leaderboard.cli.board import main

    for argv, choice in (
        (["run", "--predictors", "nope"], "'nearest_direction'"),
        (["run", "--data-layout", "nope"], "'hint_grid'"),
        (["validate", "m:f", "--layout", "nope"], "'sort_bins'"),
    ):
        with pytest.raises(SystemExit):
            main(argv)
        assert choice in capsys.readouterr().err


# -- result reprs ------------------------------------------------------------------------------


def test_offline_result_repr_is_a_short_summary() -> None:
    import baselines
    from human_models.synthesis import synthesize
    from leaderboard.protocol.offline import evaluate_offline

    data = synthesize("grid_2x2", n_per_class=3, subjects=2, seed=1)
    result = evaluate_offline(baselines.make("nearest_direction"), data)
    text = repr(result)
    assert str(result) == text and len(text.splitlines()) == 2 and len(text) < 600
    assert f"M1 {result.m1:.1f} %" in text and f"{result.n_reaches} reaches" in text
    assert "'nearest_direction' on 'grid_2x2'" in text
    assert f"curve_time {result.curve_time.shape}" in text and "array(" not in text


def _task_result(n: int, online: bool):
    from human_models.stats import MeanCI
    from leaderboard.protocol.commit_score import OnlineResult
    from leaderboard.protocol.task_results import FrontPoint, Latency, PerReach, TaskResult

    ci = MeanCI(61.25, 55.0, 66.5, n)
    rng = np.random.default_rng(0)
    return TaskResult(
        task="sort_bins",
        layout="sort_bins",
        n_targets=4,
        seeds=(0, 1, 2),
        predictor_info={"name": "pft", "config": {"a": list(range(50))}},
        fit_s=(0.1, 0.1, 0.1),
        wall_s=3.0,
        phases_s={"fit": 0.3},
        primary=ci,
        m1=ci,
        m2=ci,
        m4={"20%": ci},
        nll=MeanCI(0.8, 0.7, 0.9, n),
        brier=MeanCI(0.4, 0.3, 0.5, n),
        latency=Latency.of(list(rng.random(n))),
        curve_grid=np.linspace(0, 1, 21),
        curve_time=rng.random(21),
        curve_distance=rng.random(21),
        front_offline=tuple(FrontPoint(t, 50.0, 0.5, 0.4) for t in np.linspace(0.3, 1, 30)),
        front_auc=40.0,
        per_reach=PerReach(*(tuple(rng.integers(0, 2, n).tolist()) for _ in range(6))),
        online=OnlineResult("ThresholdCommit", (), (), MeanCI(42.0, 30.5, 51.0, n), {})
        if online
        else None,
    )


def test_task_and_suite_result_reprs_are_short_summaries() -> None:
    import dataclasses

    from leaderboard.execution.entries import Entry
    from leaderboard.protocol.results import SuiteResult
    from leaderboard.protocol.suites import get_suite
    from leaderboard.protocol.task_results import FailedTask, SkippedTask
    from leaderboard.trust.failures import SubmissionFailure
    from leaderboard.trust.sandbox import FactorySpec

    task = _task_result(5000, online=False)
    text = repr(task)
    assert "\n" not in text and len(text) < 300, text
    assert "'sort_bins' on 'sort_bins': 3 seeds, 5000 reaches" in text
    assert "primary 61.2 % [55.0, 66.5]" in text and "curves (21,)" in text
    assert "commit score" not in text
    online = repr(_task_result(5000, online=True))
    assert "commit score 42.0 [30.5, 51.0]" in online and len(online) < 330
    failure = SubmissionFailure("timeout", "update took 9 s", "make update faster")
    failed = FailedTask("handover", "handover", 2, failure, predictor_info={"x": list(range(99))})
    assert repr(failed) == (
        "FailedTask('handover' on 'handover', seed 2: [timeout] update took 9 s. "
        "Fix: make update faster)"
    )
    tasks = {"sort_bins": task, "handover": failed, "grid": SkippedTask("grid", "grid_2x2")}
    suite = SuiteResult(Entry("PFT", FactorySpec.builtin("pft")), get_suite("quick"), tasks)
    lines = repr(suite).splitlines()
    assert len(lines) == 1 + len(tasks) and max(map(len, lines)) < 150, lines
    assert lines[0].startswith("SuiteResult('PFT' on quick ") and "partial, 3 tasks" in lines[0]
    assert lines[1:] == [
        "  sort_bins: ok, primary 61.2 % [55.0, 66.5]",
        "  handover: failed (timeout, seed 2)",
        "  grid: skipped)",
    ]
    assert dataclasses.replace(task, task="x") != task  # still a plain frozen dataclass
