"""The synthetic replay folder (``qa_synth.write_replay``) and the release built from it, made once
for each test module that asks for them (a module may define its own, as test_qtypes does)."""

import pytest

from qagen.corpus.build import build

from ..qa_synth import write_replay


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    return write_replay(tmp_path_factory.mktemp("replay"))


@pytest.fixture(scope="module")
def release(replay, tmp_path_factory):
    out = tmp_path_factory.mktemp("release")
    build(replay, out, alfred=False, progress=False)
    return out
