"""``--questions online``: fresh questions per epoch replace the shards' questions, not their summaries."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import pytest

from qagen.plumbing.schema import QUESTION_QTYPES
from qagen.train.data import Example, epoch_examples, group_by_episode, held_qa_qtypes
from qagen.train.trainer import _online_pool, train

pytestmark = pytest.mark.train


class FakeOnline:
    """Stands in for qagen.generate: one question per epoch whose text names the epoch."""

    def questions(self, episode_id, seed, epoch):
        q = Example(
            f"{episode_id}/object_yes_no/00",
            "train",
            episode_id,
            "",
            "object_yes_no",
            f"Epoch {epoch} question?",
            "yes",
        )
        return {"object_yes_no": [q]}


def test_online_pool_keeps_summaries_and_redraws_questions():
    static = [
        Example("e/long_summary/00", "train", "e", "", "long_summary", "Describe.", "Walk."),
        Example("e/object_yes_no/00", "train", "e", "", "object_yes_no", "Static question?", "no"),
    ]
    by_ep = group_by_episode(static)
    for epoch in (1, 2):
        ex = epoch_examples(_online_pool(by_ep, FakeOnline(), 0, epoch, set(), frozenset()), 0, epoch)
        assert sorted(e.question for e in ex) == sorted(["Describe.", f"Epoch {epoch} question?"])


class FakeOnlineAllTypes:
    def questions(self, episode_id, seed, epoch):
        ep = episode_id
        return {q: [Example(f"{ep}/{q}/00", "train", ep, "", q, f"{q}?", "a")] for q in QUESTION_QTYPES}


@pytest.mark.parametrize("qa", ["keep", "drop", "temporal", "nontemporal"])
def test_online_pool_gives_held_out_episodes_only_their_arms_qtypes(qa):
    """Fresh questions must not leak the question types a holdout arm removed."""
    static = [Example(f"{e}/object_yes_no/00", "train", e, "", "object_yes_no", "q", "no") for e in "ho"]
    static.append(Example("o/long_summary/00", "train", "o", "", "long_summary", "Describe.", "Walk."))
    pool = _online_pool(group_by_episode(static), FakeOnlineAllTypes(), 0, 1, {"h"}, held_qa_qtypes(qa))
    assert set(pool["h"]) == held_qa_qtypes(qa)
    assert set(pool["o"]) == {"long_summary", *QUESTION_QTYPES}


def test_online_needs_release_priors(cfg_factory):
    with pytest.raises(FileNotFoundError, match="priors.json: release priors not found"):
        train(cfg_factory(questions="online"))
