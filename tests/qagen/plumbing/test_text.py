"""Episode text: type names, converted steps, human sentences."""

from __future__ import annotations

import re

import pytest

from qagen.plumbing.text import (
    clean_sentence,
    object_words,
    resolve_type,
    step_text,
    with_article,
    words_of_type,
)

WORDS = re.compile(r"^[a-z]+( [a-z]+)*$")


@pytest.mark.parametrize(("name", "words"), [
    ("AlarmClock", "alarm clock"), ("alarmclock", "alarm clock"), ("applesliced", "sliced apple"),
    ("AppleSliced", "sliced apple"), ("tvstand", "tv stand"), ("TVStand", "tv stand"), ("CD", "cd"),
    ("Glassbottle", "glass bottle"), ("BasketBall", "basketball"), ("EggCracked", "cracked egg"),
    ("toiletpaperhanger", "toilet paper hanger"), ("sinkbasin", "sink basin"),
])
def test_type_names(name, words):
    assert object_words(name) == words


def test_unknown_lower_case_type_is_segmented_from_vocabulary_words():
    # not a type of the vocabulary, but made of its words: the rule still names it
    assert object_words("towelsliced") == "sliced towel"
    assert object_words("deskclock") == "desk clock"


def test_steps_in_simple_english():
    assert step_text("PutObject", ["apple", "fridge"]) == "put the apple in the fridge"
    assert step_text("PutObject", ["keychain", "sofa"]) == "put the keychain on the sofa"
    assert step_text("PutObject", ["cloth", "bathtubbasin"]) == "put the cloth in the bathtub basin"
    assert step_text("GotoLocation", ["tvstand"]) == "go to the tv stand"
    assert step_text("PickupObject", ["alarmclock"]) == "pick up the alarm clock"
    for verb, word in [("CoolObject", "cool"), ("HeatObject", "heat"), ("CleanObject", "clean"),
                       ("SliceObject", "slice"), ("ToggleObject", "toggle")]:
        assert step_text(verb, ["desklamp"]) == f"{word} the desk lamp"
    assert with_article("apple") == "an apple" and with_article("alarm clock") == "an alarm clock"
    assert with_article("mug") == "a mug"


def test_human_sentences_cleaned():
    assert clean_sentence("  Walk to the Sink. ") == "walk to the sink"
    assert clean_sentence("Turn left") == "turn left"


@pytest.mark.alfred
def test_every_real_type_gets_a_sensible_name(alfred, work_dir):
    """Every type of every FloorPlanN-objects.json and every plan argument: plain lower-case words,
    and a plan argument names its type the way the CamelCase type does."""
    from qagen.sources.ingest import iter_ok_episodes

    types = set()
    for n in list(range(1, 31)) + list(range(201, 231)) + list(range(301, 331)) + list(range(401, 431)):
        types |= set(alfred.scene_objects(f"FloorPlan{n}"))
    assert len(types) > 100
    for t in types:
        w = words_of_type(t)
        assert WORDS.match(w), (t, w)
        assert object_words(t.lower()) == w, t  # the plan's lower-case spelling agrees
    args = {a for s in ("valid_seen", "valid_unseen") for ep in iter_ok_episodes(work_dir, s)
            for h in ep.steps for a in h.args if a}
    for a in args:
        assert resolve_type(a) is not None, a
        assert WORDS.match(object_words(a)), a
