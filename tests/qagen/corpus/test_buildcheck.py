"""``--priors`` of another priors version: the error names the generator that wrote it and what to use
(the CLI's one line for releases/v1 beside a newer release is in tests/test_edges.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from qagen.corpus.buildcheck import _check_priors
from qagen.corpus.priors import PRIORS_VERSION
from qagen.plumbing.errors import DataError

ROOT = Path(__file__).resolve().parents[3]


def _release(folder: Path, priors: dict, generator: str | None) -> Path:
    folder.mkdir(parents=True)
    (folder / "priors.json").write_text(json.dumps(priors))
    if generator is not None:
        (folder / "manifest.json").write_text(json.dumps({"generator_version": generator, "splits": {}}))
    return folder / "priors.json"


def _error(path: Path) -> str:
    with pytest.raises(DataError) as e:
        _check_priors(path)
    return str(e.value)


def test_the_newest_release_is_named_when_its_priors_are_readable(tmp_path):
    old = _release(tmp_path / "releases" / "v1", {"priors_version": "1"}, "1.0")
    new = _release(tmp_path / "releases" / "v3", {"priors_version": PRIORS_VERSION}, "9.9")
    _release(tmp_path / "releases" / "v2", {"priors_version": "1"}, "1.5")
    assert _error(old) == (
        f"--priors {old}: written by generator 1.0 (priors version 1; this build reads version "
        f"{PRIORS_VERSION}); take the priors of the newest release, {new}"
    )


def test_without_a_readable_release_it_says_to_fit_priors_on_train(tmp_path):
    old = _release(tmp_path / "releases" / "v1", {"priors_version": "1"}, "1.0")
    msg = _error(old)
    assert "written by generator 1.0" in msg
    assert msg.endswith(f"no release under {tmp_path / 'releases'} has priors of version "
                        f"{PRIORS_VERSION} yet: add train to --splits to fit them")


def test_a_lone_priors_file_names_its_own_generator_or_none(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no releases/ here
    lone = tmp_path / "copy" / "priors.json"
    lone.parent.mkdir()
    lone.write_text(json.dumps({"priors_version": "0", "generator_version": "0.9"}))
    assert "written by generator 0.9 (priors version 0;" in _error(lone)
    lone.write_text(json.dumps({"priors_version": "0"}))
    assert "written by another generator (priors version 0;" in _error(lone)


@pytest.mark.skipif(not (ROOT / "releases" / "v1" / "priors.json").exists(), reason="no releases/v1")
def test_releases_v1_priors_name_generator_1_0(monkeypatch):
    monkeypatch.chdir(ROOT)
    msg = _error(Path("releases/v1/priors.json"))
    assert msg.startswith("--priors releases/v1/priors.json: written by generator 1.0 (priors version 1;")
