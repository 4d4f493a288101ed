"""The dependency lock: the installed set is the lock's, the lock covers and satisfies every
dependency pyproject.toml declares, every pin carries hashes, and a result records the lock's
digest."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import pytest
import tomllib
from packaging.requirements import Requirement

from human_models import provenance

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / provenance.LOCK_NAME


def _declared() -> list[Requirement]:
    """Every requirement of pyproject.toml: the dependencies and every extra's."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        reqs += extra
    return [Requirement(r) for r in reqs]


def test_the_installed_packages_are_the_locks() -> None:
    """Fails on any package whose installed version differs from the lock, a locked package
    that is missing and a package installed beside the lock."""
    wrong = provenance.lock_mismatches(LOCK)
    assert not wrong, (
        "the installed packages differ from requirements.lock (re-create .venv with "
        "`rm -r .venv && bash scripts/bootstrap.sh`, or refresh the lock with "
        "`bash scripts/lock.sh` after a dependency change):\n" + "\n".join(wrong)
    )


def test_the_lock_pins_and_satisfies_every_declared_dependency() -> None:
    """A dependency added to pyproject.toml without refreshing the lock, or a lock pin outside
    pyproject's range, fails here."""
    pins = provenance.read_lock(LOCK)
    for req in _declared():
        name = provenance.normalize(req.name)
        assert name in pins, f"{req} is declared in pyproject.toml but not in the lock"
        assert req.specifier.contains(pins[name], prereleases=True), (req, pins[name])


def test_every_pin_carries_a_hash() -> None:
    """`pip install --require-hashes` needs a hash for each pin: the lock has one or more
    SHA-256 digests below every ``name==version`` line."""
    blocks = re.split(r"\n(?=[A-Za-z0-9])", LOCK.read_text())
    pins = [b for b in blocks if "==" in b.split("\n", 1)[0]]
    assert len(pins) == len(provenance.read_lock(LOCK))
    for block in pins:
        assert re.search(r"--hash=sha256:[0-9a-f]{64}", block), block.split("\n", 1)[0]


def test_read_lock_and_mismatches_on_a_written_lock(tmp_path: Path) -> None:
    """An independent lock: one right pin, one wrong version, one missing package; the
    installed set has many packages the lock lacks."""
    have = provenance.installed_versions()
    lock = tmp_path / "requirements.lock"
    lock.write_text(
        f"numpy=={have['numpy']} \\\n    --hash=sha256:{'0' * 64}\n"
        "scipy==0.0.1 \\\n    --hash=sha256:" + "1" * 64 + "\n"
        "no-such-dist-xyz==1.0\n"
    )
    assert provenance.read_lock(lock) == {
        "numpy": have["numpy"],
        "scipy": "0.0.1",
        "no-such-dist-xyz": "1.0",
    }
    wrong = provenance.lock_mismatches(lock)
    assert f"scipy: installed {have['scipy']}, locked 0.0.1" in wrong
    assert "no-such-dist-xyz: locked 1.0, not installed" in wrong
    assert not any(w.startswith("numpy:") for w in wrong)
    assert any(w.startswith("torch:") and w.endswith("not in the lock") for w in wrong)
    assert provenance.lock_digest(lock) == hashlib.sha256(lock.read_bytes()).hexdigest()


def test_a_file_without_pins_is_refused(tmp_path: Path) -> None:
    empty = tmp_path / "requirements.lock"
    empty.write_text("# nothing pinned\n")
    with pytest.raises(ValueError, match=r"scripts/lock\.sh"):
        provenance.read_lock(empty)


def test_a_record_names_the_lock_and_the_machine() -> None:
    """The ``environment`` block of a result: the lock's digest, whether the install is the
    lock's, and the CPU it ran on."""
    env = provenance.environment({"numpy": "x"})
    assert env["lock_sha256"] == hashlib.sha256(LOCK.read_bytes()).hexdigest()
    assert env["lock_matches"] is True
    assert env["packages"] == {"numpy": "x"}
    assert env["machine"]["cpu"] and env["machine"]["cpu_count"] >= 1


def test_a_distribution_added_to_sys_path_at_run_time_is_not_an_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A package that puts its bundled third-party folder on ``sys.path`` (Ray does) adds no
    installed distribution: only site-packages is compared with the lock."""
    info = tmp_path / "bundled_dist-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: bundled-dist\nVersion: 1.0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "bundled-dist" not in provenance.installed_versions()
    assert not provenance.lock_mismatches(LOCK)
