"""qagen.corpus.confusable: which types annotators name with each other's words, and the generator's API."""

from __future__ import annotations

import json
from dataclasses import replace
from importlib import resources

import pytest

from qagen.corpus import confusable as conf
from qagen.sources.episode import Annotation, HighStep, parse_episode

from ...scripts import load_script
from ..sources.test_episode import small_traj

BASE = parse_episode(small_traj(), "train", "t/trial_T0000_test", "fixture")


def _episode(i: int, steps: list[tuple[str, tuple[str, ...]]], descs: list[str]):
    high = tuple(HighStep(k, a, args, {}) for k, (a, args) in enumerate(steps))
    return replace(
        BASE, episode_id=f"trial_{i:04d}", high_pddl=high, annotations=(Annotation("x", tuple(descs)),)
    )


def _fixture_episodes():
    """Mugs called "cup" 30 times in 100 (Cups always "cup"); the counter named beside the mug as
    often as instead of it; apples called "fruit"; knives in 10 sentences called "spoon" (too few)."""
    eps = []
    for i in range(100):
        mug = "cup" if i % 10 < 3 else "mug"
        where = " on the counter" if i % 2 else ""
        eps.append(
            _episode(
                i,
                [
                    ("GotoLocation", ("countertop",)),
                    ("PickupObject", ("mug",)),
                    ("PutObject", ("mug", "sinkbasin")),
                ],
                ["Walk to the counter.", f"Pick up the {mug}{where}.", f"Put the {mug} in the sink."],
            )
        )
        eps.append(
            _episode(
                1000 + i,
                [("PickupObject", ("cup",)), ("SliceObject", ("apple",))],
                [
                    "Grab the cup from the counter.",
                    "Cut the fruit into slices." if i % 4 == 0 else "Slice the apple.",
                ],
            )
        )
        if i < 40:
            knife = "spoon" if i < 10 else "knife"
            eps.append(
                _episode(
                    2000 + i,
                    [("PickupObject", ("knife",)), ("PickupObject", ("applesliced",))],
                    [f"Pick up the {knife}.", "Pick up a slice of apple."],
                )
            )
    return eps


@pytest.fixture(scope="module")
def measured():
    return conf.measure(_fixture_episodes())


def test_named_types_longest_match_and_plurals():
    assert conf.named_types("Pick up the butter knife.") == {"ButterKnife"}
    assert conf.named_types("pick up the knife next to the mugs") == {"Knife", "Mug"}
    assert conf.named_types("Put the slice of apple on the counter") == {"AppleSliced", "CounterTop"}
    assert conf.named_types("Turn around and walk to the table.") == set()


def test_substitution_is_found_and_co_mention_is_not(measured):
    assert ["Cup", "Mug"] in measured["pairs"]
    (mug,) = [d for d in measured["directed"] if d["type"] == "Mug"]
    # 2 mug steps x 100 episodes; 60 sentences say "cup", none of them beside "mug".
    assert (mug["named_as"], mug["sentences"], mug["without_own"], mug["beside_own"]) == ("Cup", 60, 1.0, 0.0)
    assert mug["excess"] == pytest.approx(60 / 200)
    flat = {tuple(p) for p in measured["pairs"]}
    # The counter is named beside the mug as often as instead of it: a location, not a name.
    assert ("CounterTop", "Mug") not in flat
    # The sink is a place (a receptacle, never picked up); a slice is the apple in another state.
    assert not any("SinkBasin" in p or {"Apple", "AppleSliced"} == set(p) for p in flat)
    # "spoon" for a knife: 10 sentences, under MIN_SENTENCES.
    assert ("Knife", "Spoon") not in flat
    assert measured["counts"]["per_type"]["Mug"] == {"sentences": 200, "own_name": 140}
    assert measured["counts"]["episodes"] == 240


def test_threshold_is_the_documented_one(measured):
    more = _fixture_episodes() + [
        _episode(3000 + i, [("PickupObject", ("knife",))], ["Pick up the spoon."]) for i in range(10)
    ]
    again = conf.measure(more)
    # 20 "spoon" sentences of 50 knife sentences: 0.4 >= MIN_EXCESS and 20 >= MIN_SENTENCES.
    assert ["Knife", "Spoon"] in again["pairs"]
    assert conf.measure(_fixture_episodes()) == measured  # deterministic


def test_partners_are_symmetric():
    table = conf.partners([["Cup", "Mug"], ["Bowl", "Cup"]])
    assert table == {"Cup": {"Mug", "Bowl"}, "Mug": {"Cup"}, "Bowl": {"Cup"}}


def test_shipped_data_api():
    data = json.loads(resources.files("qagen").joinpath("data/confusable.json").read_text())
    assert data["pairs"] and data["inputs"]["json_2.1.0_train.tar.zst"]
    for a, b in data["pairs"]:
        assert b in conf.confusable_with(a) and a in conf.confusable_with(b)
        assert conf.confusable(a, b) and conf.confusable(b, a)
    assert "Cup" in conf.confusable_with("Mug") and "Knife" in conf.confusable_with("ButterKnife")
    assert conf.confusable_with("Television") == frozenset()
    assert conf.confusable_with("PotatoSliced") == conf.confusable_with("Potato")


def test_names_type_for_complex_action_sentences():
    assert conf.names_type("Pick up the cup on the counter.", "Mug")  # a confusable partner
    assert conf.names_type("pick up the mug", "mug")  # a plan argument
    assert conf.names_type("Grab the knife from the table.", "butterknife")
    assert conf.names_type("Put the slice of apple in the fridge.", "Apple")  # its sliced state
    assert not conf.names_type("Turn around and walk to the table.", "DiningTable")
    assert not conf.names_type("Pick up the apple.", "Mug")


@pytest.mark.alfred
@pytest.mark.slow
def test_shipped_file_is_what_alfred_train_gives(alfred, tmp_path):
    """Regenerating from ALFRED's train split gives the shipped file, byte for byte."""
    script = load_script("scripts/confusable.py", "confusable_script")
    out = tmp_path / "confusable.json"
    assert script.main(["--alfred", str(alfred.path), "--data", str(out)]) == 0
    shipped = resources.files("qagen").joinpath("data/confusable.json").read_bytes()
    assert out.read_bytes() == shipped
    data = json.loads(shipped)
    assert data["counts"]["episodes"] == 6574
    assert {("Cup", "Mug"), ("ButterKnife", "Knife"), ("Pan", "Pot")} <= {tuple(p) for p in data["pairs"]}
