"""The extended types' questions come from one template each: every question of the newest
release's extended config is read back by its type's template into slots that write the same
question again and that agree with the row's own columns."""

from __future__ import annotations

from pathlib import Path

import pytest

from qagen.corpus.extended import TYPES
from qagen.corpus.extended.object_states import CHANGES
from qagen.corpus.extended.order import before, before_steps
from qagen.plumbing.text import plural_words, step_of_past, with_article, words_of_type
from qagen.release.stats import read_manifest, read_split

EXTENDED = Path(__file__).resolve().parents[3] / "releases" / "v7" / "extended"
SPLITS = ("train", "valid_seen", "valid_unseen")


def _thing(r) -> str:
    return with_article(words_of_type(r["objects"][0]))


# Per type: whether a row's slots say what its other columns say (its object, options, answer).
AGREES = {
    "count": lambda s, r: s["things"] == plural_words(r["objects"][0]),
    "seen_by": lambda s, r: s["thing"] == _thing(r) and step_of_past(s["step"]) is not None,
    "order_yes_no": lambda s, r: before(*before_steps(r["question"])) == r["question"]
    and step_of_past(s["last"]) is not None,
    "order_either_or": lambda s, r: [s["a"], s["b"]] == list(r["choices"]) and r["answer"] in r["choices"],
    "object_state_yes_no": lambda s, r: s["verb"] in CHANGES and s["object"] != "",
    "take_out": lambda s, r: r["answer"] == _thing(r) and s["container"] != "",
}


@pytest.fixture(scope="module")
def rows():
    if not (EXTENDED / "manifest.json").is_file():
        pytest.skip("releases/v7/extended is not here")
    m = read_manifest(EXTENDED)
    cols = ["qtype", "question", "answer", "objects", "choices"]
    return [r for s in SPLITS for r in read_split(EXTENDED, s, cols, m).to_pylist()]


def test_every_extended_type_has_a_template_and_a_field_check():
    assert {t.name for t in TYPES} == set(AGREES)
    assert all(t.templates for t in TYPES)


def test_every_question_round_trips_through_its_types_template(rows):
    for t in TYPES:
        mine = [r for r in rows if r["qtype"] == t.name]
        assert len(mine) > 100, t.name  # each type is asked in the release
        for r in mine:
            parsed = [(tm, s) for tm in t.templates if (s := tm.parse(r["question"])) is not None]
            assert len(parsed) == 1, r["question"]
            tm, slots = parsed[0]
            assert tm.text(**slots) == r["question"]
            assert AGREES[t.name](slots, r), r


def test_a_question_in_other_words_is_read_by_no_template(rows):
    for t in TYPES:
        q = next(r["question"] for r in rows if r["qtype"] == t.name)
        for changed in (q.removesuffix("?"), "so " + q, q.replace(" you ", " we ", 1)):
            assert all(tm.parse(changed) is None for tm in t.templates), changed
