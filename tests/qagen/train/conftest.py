"""Trainer tests: a tiny synthetic corpus shared per session. The modules that need torch or
transformers skip themselves (``tests.extras.need("train")``); the rest run on a core + dev install."""

from __future__ import annotations

import pytest

from .synth import write_corpus


@pytest.fixture(scope="session")
def corpus(tmp_path_factory):
    """(release, replay) folders of a hand-made corpus: 8 train, 3 + 3 valid episodes."""
    return write_corpus(tmp_path_factory.mktemp("corpus"))


@pytest.fixture()
def cfg_factory(corpus, tmp_path):
    from qagen.train.config import TrainConfig

    release, replay = corpus

    def make(**kw):
        base = dict(
            release=str(release),
            out=str(tmp_path / "run"),
            replay=str(replay),
            epochs=1,
            batch_size=16,
            progress=False,
            bridge_channels=(32, 16, 8),
            threads=1,
        )
        base.update(kw)
        return TrainConfig(**base)

    return make


@pytest.fixture(scope="session")
def extended_corpus(tmp_path_factory):
    """(release, replay, extended folder): :func:`corpus`'s with several instances per type in the
    states and a folder of the six extended types (``synth.write_extended_corpus``)."""
    from .synth import write_extended_corpus

    return write_extended_corpus(tmp_path_factory.mktemp("extended"))
