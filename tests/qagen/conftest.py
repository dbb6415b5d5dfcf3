"""Fixtures shared by the release and scoring tests."""

from __future__ import annotations

import pytest

from qagen.corpus.build import build
from qagen.corpus.extended.build import build_extended
from qagen.plumbing import qtypes
from qagen.plumbing.qtypes import QTypeSpec

from .qa_synth import write_replay


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(replay, release): the synthetic replay and a default build of it."""
    replay = write_replay(tmp_path_factory.mktemp("replay"))
    out = tmp_path_factory.mktemp("release")
    build(replay, out, alfred=False, progress=False)
    return replay, out


@pytest.fixture(scope="module")
def v6(tmp_path_factory):
    """(replay, release): the nine types, then the extended config into the same folder (as v6 was
    first made)."""
    replay = write_replay(tmp_path_factory.mktemp("replay"))
    out = tmp_path_factory.mktemp("v6") / "r"
    build(replay, out, alfred=False, progress=False)
    build_extended(replay, out, priors=out / "priors.json")
    return replay, out


@pytest.fixture
def toy():
    """A type known by its record alone (no generator, no reader rule), forgotten after the test."""
    s = QTypeSpec("toy_opened_yes_no", "action", "yes_no", evidence="named_step")
    qtypes.add_spec(s)
    yield s.name
    qtypes.remove_spec(s.name)
