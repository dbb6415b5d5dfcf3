"""The extended types' English: the plural of every type a count question can name, and the past
tense of every plan step a seen_by or order question puts after "before you", over the types and
steps of the real train and valid splits (releases/v6's extended rows and room universes).
The nine types keep the paper's templates and are not read here."""

from __future__ import annotations

from pathlib import Path

import pytest

from qagen.corpus.extended import counting, order, seen_by
from qagen.corpus.priors import Priors
from qagen.plumbing.text import (
    PAST_VERBS,
    THOR_TYPES,
    VERB_TEMPLATES,
    past_step,
    plural_words,
    step_of_past,
    step_text,
    words_of_type,
)
from qagen.release.stats import read_manifest, read_split

# Generator 6 asked these types in the same words as this code, save the plurals and tenses fixed here.
V6 = Path(__file__).resolve().parents[3] / "releases" / "v6"
SPLITS = ("train", "valid_seen", "valid_unseen")
# Every type the train and valid count rows of generator 6 name, and its plural as English writes
# it: the mass nouns in their units, -o nouns in -oes, the acronym written out (questions are
# lower-case).
COUNT_PLURALS = {
    "AlarmClock": "alarm clocks", "Apple": "apples", "Book": "books", "Bowl": "bowls", "Box": "boxes",
    "Bread": "loaves of bread", "ButterKnife": "butter knives", "CD": "compact discs", "Candle": "candles",
    "CellPhone": "cellphones", "Cloth": "cloths", "CreditCard": "credit cards", "Cup": "cups",
    "DishSponge": "dish sponges", "Egg": "eggs", "Fork": "forks", "Glassbottle": "glass bottles",
    "HandTowel": "hand towels", "Kettle": "kettles", "KeyChain": "keychains", "Knife": "knives",
    "Ladle": "ladles", "Laptop": "laptops", "Lettuce": "heads of lettuce", "Mug": "mugs",
    "Newspaper": "newspapers", "Pan": "pans", "Pen": "pens", "Pencil": "pencils",
    "PepperShaker": "pepper shakers", "Pillow": "pillows", "Plate": "plates", "Pot": "pots",
    "Potato": "potatoes", "RemoteControl": "remote controls", "SaltShaker": "salt shakers",
    "SoapBar": "soap bars", "SoapBottle": "soap bottles", "Spatula": "spatulas", "Spoon": "spoons",
    "SprayBottle": "spray bottles", "Statue": "statues", "TissueBox": "tissue boxes",
    "ToiletPaper": "rolls of toilet paper", "Tomato": "tomatoes", "Vase": "vases", "Watch": "watches",
    "WateringCan": "watering cans", "WineBottle": "wine bottles",
}
# The other types a room's universe offers a count question (none of them was kept in generator
# 6's rows), where the -s rule alone would be wrong.
OTHER_PLURALS = {
    "Blinds": "blinds", "Boots": "pairs of boots", "Curtains": "curtains", "LightSwitch": "light switches",
    "ScrubBrush": "scrub brushes", "Shelf": "shelves", "ShowerGlass": "shower glasses",
}


@pytest.fixture(scope="module")
def extended_rows():
    folder = V6 / "extended"
    if not (folder / "manifest.json").is_file():
        pytest.skip("releases/v6 is not here")
    m = read_manifest(folder)
    return [r for s in SPLITS for r in read_split(folder, s, ["qtype", "question", "objects", "choices"], m)
            .to_pylist()]


def test_every_counted_type_has_its_english_plural(extended_rows):
    counted = {r["objects"][0] for r in extended_rows if r["qtype"] == "count"}
    assert counted == set(COUNT_PLURALS)
    assert {t: plural_words(t) for t in counted} == COUNT_PLURALS
    assert counting.question("Potato") == "how many potatoes did you see?"


def test_every_type_a_room_may_count_has_its_english_plural():
    """A count question may name any type of a room's universe or of the episode's scene (ALFRED's
    scenes hold the vocabulary's types): the table's words, else the regular -s."""
    pri = Priors.load(V6 / "priors.json")
    universe = {t for r in pri.rooms for t in pri.room(r).object_universe} | set(THOR_TYPES)
    countable = set(counting.countable(universe, type("Facts", (), {"steps": ()})))
    assert set(OTHER_PLURALS) <= countable and set(COUNT_PLURALS) <= countable
    table = COUNT_PLURALS | OTHER_PLURALS
    regular = {t: plural_words(t) for t in countable - set(table)}
    assert regular == {t: words_of_type(t) + "s" for t in regular}
    assert {t: plural_words(t) for t in table} == table


def _steps_after_before(rows) -> set[str]:
    """The step texts after "before you" in generator 6's seen_by and order_yes_no rows (it wrote
    them as the plan does, in the present), and every order either/or option."""
    out = set()
    for r in rows:
        if r["qtype"] in ("seen_by", "order_yes_no"):
            out.add(r["question"].rsplit(" before you ", 1)[1].removesuffix("?"))
        elif r["qtype"] == "order_either_or":
            out |= set(r["choices"])
    return out


def test_every_step_after_before_is_in_the_past_tense(extended_rows):
    steps = _steps_after_before(extended_rows)
    verbs = {v for s in steps for v in PAST_VERBS if s.startswith(v + " ")}
    # Every verb a plan step can start with occurs in the real rows, and has a past tense.
    templates = {t.split(" {")[0].removesuffix(" the") for t in VERB_TEMPLATES.values()}
    assert verbs == set(PAST_VERBS) == templates | {"put"}
    for s in steps:
        past = past_step(s)
        assert past != s or s.startswith("put "), s
        assert step_of_past(past) == s
    assert past_step(step_text("GotoLocation", ["sinkbasin"])) == "went to the sink basin"
    assert step_of_past("go to the sink basin") is None  # a present-tense clause is not the template's


def test_the_templates_say_the_moment_in_the_past():
    assert seen_by.question("Cabinet", "go to the sink basin") == \
        "had you seen a cabinet before you went to the sink basin?"
    q = order.before("pick up the apple", "heat the apple")
    assert q == "did you pick up the apple before you heated the apple?"
    assert order._steps(q) == ("pick up the apple", "heat the apple")
    # the present tense generator 6 wrote parses as no order question of this code
    assert order._steps("did you pick up the apple before you heat the apple?") is None
