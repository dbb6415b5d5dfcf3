"""Fixtures shared by the release and scoring tests."""

from __future__ import annotations

import pytest

from qagen.corpus.build import build

from .qa_synth import write_replay


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(replay, release): the synthetic replay and a default build of it."""
    replay = write_replay(tmp_path_factory.mktemp("replay"))
    out = tmp_path_factory.mktemp("release")
    build(replay, out, alfred=False, progress=False)
    return replay, out
