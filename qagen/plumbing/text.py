"""Episode text: AI2-THOR type names as words, plan steps in simple English, human sentences.

Names are derived by rule from the type string (CamelCase split, "Sliced"/"Cracked" moved to
the front, lower-case), so a type the vocabulary below lacks still gets a sensible name.
Plan arguments are lower-case ("alarmclock"); they are mapped back to their CamelCase type
through the vocabulary (plus any types the caller knows, e.g. the scene's inventory), and,
failing that, segmented into the words the vocabulary's types are made of.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from functools import lru_cache

# AI2-THOR 2.1 object types found in ALFRED scenes (gen/layouts/*-objects.json) and the
# state-change types the simulator creates (slices, cracked egg). Only used to map lower-case
# plan arguments back to CamelCase and to learn the words types are made of.
THOR_TYPES = (
    "AlarmClock", "Apple", "AppleSliced", "ArmChair", "BaseballBat", "BasketBall", "Bathtub", "BathtubBasin",
    "Bed", "Blinds", "Book", "Boots", "Bottle", "Bowl", "Box", "Bread", "BreadSliced", "ButterKnife", "CD",
    "Cabinet", "Candle", "Cart", "CellPhone", "Chair", "Cloth", "CoffeeMachine", "CoffeeTable", "CounterTop",
    "CreditCard", "Cup", "Curtains", "Desk", "DeskLamp", "DiningTable", "DishSponge", "Drawer", "Dresser",
    "Egg", "EggCracked", "Faucet", "FloorLamp", "Footstool", "Fork", "Fridge", "GarbageCan", "Glassbottle",
    "HandTowel", "HandTowelHolder", "HousePlant", "Kettle", "KeyChain", "Knife", "Ladle", "Lamp", "Laptop",
    "LaundryHamper", "LaundryHamperLid", "Lettuce", "LettuceSliced", "LightSwitch", "Microwave", "Mirror",
    "Mug", "Newspaper", "Ottoman", "Painting", "Pan", "PaperTowel", "PaperTowelRoll", "Pen", "Pencil",
    "PepperShaker", "Pillow", "Plate", "Plunger", "Poster", "Pot", "Potato", "PotatoSliced", "RemoteControl",
    "Safe", "SaltShaker", "ScrubBrush", "Shelf", "ShowerCurtain", "ShowerDoor", "ShowerGlass", "ShowerHead",
    "SideTable", "Sink", "SinkBasin", "SoapBar", "SoapBottle", "Sofa", "Spatula", "Spoon", "SprayBottle",
    "Statue", "StoveBurner", "StoveKnob", "TVStand", "TeddyBear", "Television", "TennisRacket", "TissueBox",
    "Toaster", "Toilet", "ToiletPaper", "ToiletPaperHanger", "Tomato", "TomatoSliced", "Towel", "TowelHolder",
    "Vase", "Watch", "WateringCan", "Window", "WineBottle",
)

# Where the CamelCase split gives two words for what English writes as one (or the type's own
# casing hides a word break). Everything else comes from the rule.
_WORD_FIXES = {
    "basket ball": "basketball",
    "counter top": "countertop",
    "arm chair": "armchair",
    "glassbottle": "glass bottle",
    "key chain": "keychain",
    "cell phone": "cellphone",
}
# State-change suffixes AI2-THOR appends to a type ("AppleSliced", "EggCracked"); English puts them
# first ("sliced apple").
STATE_SUFFIXES = ("Sliced", "Cracked")
_STATE_SUFFIXES = tuple(s.lower() for s in STATE_SUFFIXES)

# Receptacles one puts things *in* (ALFRED's fillable receptacles, plus the other hollow containers of
# ALFRED plans: a box, safe, hamper, pot, pan, bowl, cup or mug holds what is put in it).
IN_RECEPTACLES = frozenset(
    {
        "sinkbasin", "sink", "bathtubbasin", "bathtub", "cabinet", "fridge", "garbagecan", "microwave",
        "drawer", "box", "safe", "laundryhamper", "pot", "pan", "bowl", "cup", "mug",
    }
)

VERB_TEMPLATES = {
    "GotoLocation": "go to the {0}",
    "PickupObject": "pick up the {0}",
    "CoolObject": "cool the {0}",
    "HeatObject": "heat the {0}",
    "CleanObject": "clean the {0}",
    "SliceObject": "slice the {0}",
    "ToggleObject": "toggle the {0}",
}
VERBS = (*VERB_TEMPLATES, "PutObject")

# Words for the low actions' verbs, as the questions say them ("did you pick up the cloth?"): the
# trainer's episode words and the prompts' episode text both write them.
ACTION_WORDS = {
    "GotoLocation": "go to",
    "PickupObject": "pick up",
    "PutObject": "put",
    "OpenObject": "open",
    "CloseObject": "close",
    "ToggleObjectOn": "turn on",
    "ToggleObjectOff": "turn off",
    "SliceObject": "slice",
}

_CAMEL = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")


def camel_words(type_name: str) -> list[str]:
    """"TVStand" → ["tv", "stand"]; "AlarmClock" → ["alarm", "clock"]."""
    return [w.lower() for w in _CAMEL.findall(type_name)]


@lru_cache(maxsize=8192)
def words_of_type(type_name: str) -> str:
    """Words for a CamelCase AI2-THOR type: "AppleSliced" → "sliced apple"."""
    words = camel_words(type_name)
    if not words:
        return type_name.lower()
    if len(words) > 1 and words[-1] in _STATE_SUFFIXES:
        words = [words[-1], *words[:-1]]
    text = " ".join(words)
    for old, new in _WORD_FIXES.items():
        text = re.sub(rf"\b{old}\b", new, text)
    return text


@lru_cache(maxsize=1)
def _vocab_parts() -> frozenset[str]:
    return frozenset(w for t in THOR_TYPES for w in camel_words(t))


def _segment(lower: str) -> list[str] | None:
    """Split a lower-case run into vocabulary words (fewest pieces), or None."""
    parts = _vocab_parts()
    best: list[list[str] | None] = [None] * (len(lower) + 1)
    best[0] = []
    for end in range(1, len(lower) + 1):
        for start in range(end):
            if best[start] is not None and lower[start:end] in parts:
                cand = [*best[start], lower[start:end]]  # type: ignore[misc]
                if best[end] is None or len(cand) < len(best[end]):  # type: ignore[arg-type]
                    best[end] = cand
    return best[-1]


@lru_cache(maxsize=1)
def _lower_to_type() -> dict[str, str]:
    return {t.lower(): t for t in THOR_TYPES}


def resolve_type(name: str, known: Iterable[str] = ()) -> str | None:
    """CamelCase type for a plan argument ("alarmclock" → "AlarmClock"), None if unknown."""
    if not name.islower():
        return name
    t = _lower_to_type().get(name)
    if t is not None:
        return t
    for t in known:
        if t.lower() == name:
            return t
    return None


def object_words(name: str, known: Iterable[str] = ()) -> str:
    """Words for a type or a lower-case plan argument: "alarmclock" → "alarm clock"."""
    t = resolve_type(name, known)
    if t is not None:
        return words_of_type(t)
    # An argument outside the vocabulary: a state suffix, then vocabulary words if it splits.
    for suf in _STATE_SUFFIXES:
        if name.endswith(suf) and len(name) > len(suf):
            return f"{suf} {object_words(name[: -len(suf)], known)}"
    seg = _segment(name)
    return words_of_type("".join(w.capitalize() for w in seg)) if seg else name


def article(words: str) -> str:
    """"a" or "an" before a noun phrase (by its first letter, which is right for every type)."""
    return "an" if words[:1] in "aeiou" and words else "a"


def with_article(words: str) -> str:
    return f"{article(words)} {words}"


def step_text(action: str, args: Sequence[str], known: Iterable[str] = ()) -> str:
    """One plan step in simple English, as the paper converts ALFRED's high-level PDDL."""
    lookup = _lower_to_type()
    if all(a in lookup for a in args):
        return _step_text(action, tuple(args), ())
    return _step_text(action, tuple(args), tuple(known))


@lru_cache(maxsize=65536)
def _step_text(action: str, args: tuple[str, ...], known: tuple[str, ...]) -> str:
    if action == "PutObject":
        obj, rec = args[0], args[1]
        prep = "in" if rec in IN_RECEPTACLES or rec.lower() in IN_RECEPTACLES else "on"
        return f"put the {object_words(obj, known)} {prep} the {object_words(rec, known)}"
    tmpl = VERB_TEMPLATES.get(action)
    if tmpl is None:
        raise ValueError(f"no English template for plan action {action!r}")
    return tmpl.format(object_words(args[0], known))


# Plurals English does not form by adding -s or -es, keyed by a type's words or their last word.
# A mass noun counts in its units ("how many loaves of bread"), a pair in pairs. The corpus's
# questions are lower-case (schemas/qa_row.schema.json), so where "cds" would read as a word and
# "CDs" break that, the acronym is written out, as annotators do ("compact disc", ALIASES).
_PLURALS = {
    "toilet paper": "rolls of toilet paper", "bread": "loaves of bread", "lettuce": "heads of lettuce",
    "boots": "pairs of boots", "blinds": "blinds", "curtains": "curtains",
    "knife": "knives", "loaf": "loaves", "shelf": "shelves", "potato": "potatoes", "tomato": "tomatoes",
    "cd": "compact discs",
}


def plural_words(type_name: str) -> str:
    """The plural of a type's words: "ButterKnife" → "butter knives", "Potato" → "potatoes",
    "ToiletPaper" → "rolls of toilet paper"."""
    words = words_of_type(type_name)
    if words in _PLURALS:
        return _PLURALS[words]
    *head, last = words.split()
    if last in _PLURALS:
        last = _PLURALS[last]
    elif re.search(r"(s|x|z|ch|sh)$", last):
        last += "es"
    elif re.search(r"[^aeiou]y$", last):
        last = last[:-1] + "ies"
    else:
        last += "s"
    return " ".join([*head, last])


# The plan steps' verbs (step_text's templates) in the past tense, for a clause about a moment
# of the episode ("before you went to the sink basin").
PAST_VERBS = {
    "go to": "went to", "pick up": "picked up", "put": "put", "cool": "cooled", "heat": "heated",
    "clean": "cleaned", "slice": "sliced", "toggle": "toggled",
}
_PAST = re.compile(r"^(" + "|".join(map(re.escape, PAST_VERBS)) + r") ")
_BASE = {v: k for k, v in PAST_VERBS.items()}
_BASE_OF_PAST = re.compile(r"^(" + "|".join(map(re.escape, _BASE)) + r") ")


def past_step(text: str) -> str:
    """A plan step's text in the past tense: "go to the sink basin" → "went to the sink basin"."""
    m = _PAST.match(text)
    if m is None:
        raise ValueError(f"no past tense for plan step {text!r}")
    return PAST_VERBS[m[1]] + text[m.end(1):]


def step_of_past(text: str) -> str | None:
    """The plan step's text a :func:`past_step` clause says (None for another clause): its inverse."""
    m = _BASE_OF_PAST.match(text)
    return _BASE[m[1]] + text[m.end(1):] if m else None


def clean_sentence(s: str) -> str:
    """A human sentence as the corpus uses it: lower-case, trimmed, final period dropped."""
    s = s.strip().lower()
    if s.endswith("."):
        s = s[:-1].rstrip()
    return s


def usable_sentence(s: str) -> bool:
    """A cleaned sentence a question can quote: non-empty, on one line."""
    return bool(s) and "\n" not in s and "\r" not in s and "\t" not in s


def long_summary(step_texts: Sequence[str]) -> str:
    return ", ".join(step_texts)


@lru_cache(maxsize=1 << 16)  # a split's stages ask it of the same few thousand ids millions of times
def object_type(object_id: str) -> str:
    """AI2-THOR objectType of an objectId: "Apple|+00.10|...|AppleSliced_1" → "AppleSliced"."""
    parts = object_id.split("|")
    if len(parts) > 4:
        return parts[4].split("_", 1)[0]
    return parts[0]


# Names annotators use beside the split type name (from reading ALFRED's high_descs).
ALIASES: dict[str, tuple[str, ...]] = {
    "AlarmClock": ("clock",),
    "ArmChair": ("armchair", "chair"),
    "BaseballBat": ("bat",),
    "BasketBall": ("basketball",),
    "BathtubBasin": ("bathtub", "tub"),
    "Bread": ("loaf",),
    "ButterKnife": ("butter knives",),
    "CD": ("disc", "disk", "compact disc"),
    "CellPhone": ("cellphone", "phone", "smartphone"),
    "Cloth": ("rag", "washcloth"),
    "CoffeeMachine": ("coffee maker", "coffeemaker"),
    "CounterTop": ("counter", "countertop"),
    "CreditCard": ("card",),
    "DeskLamp": ("lamp",),
    "DishSponge": ("sponge",),
    "FloorLamp": ("lamp",),
    "Fridge": ("refrigerator",),
    "GarbageCan": ("trash can", "trashcan", "trash bin", "garbage bin", "bin", "wastebasket"),
    "Glassbottle": ("glass bottle",),
    "HandTowel": ("hand towel",),
    "KeyChain": ("keychain", "keys", "key", "key ring"),
    "Knife": ("knives",),
    "Laptop": ("computer",),
    "LaundryHamper": ("hamper",),
    "Lettuce": ("head of lettuce",),
    "PaperTowelRoll": ("paper towel", "paper towels"),
    "RemoteControl": ("remote", "controller"),
    "Shelf": ("shelves",),
    "SideTable": ("end table", "nightstand", "night stand"),
    "SinkBasin": ("sink",),
    "SoapBar": ("bar of soap",),
    "SoapBottle": ("bottle of soap", "soap dispenser"),
    "Sofa": ("couch",),
    "SprayBottle": ("spray",),
    "StoveBurner": ("burner", "stove"),
    "TeddyBear": ("bear",),
    "TennisRacket": ("racket", "racquet"),
    "Television": ("tv",),
    "TissueBox": ("tissues", "box of tissues"),
    "ToiletPaper": ("roll of toilet paper",),
    "TVStand": ("tv stand",),
    "WineBottle": ("wine",),
}


def type_words(object_type: str) -> list[str]:
    """The words that count as mentioning an AI2-THOR type in a summary (lower case, sorted)."""
    # "ButterKnife" -> "butter knife", "TVStand" -> "tv stand", "CD" -> "cd"
    split = re.sub(r"(?<=[a-z0-9])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])", " ", object_type).lower()
    # words_of_type is how the generator names the type in its plan-step long summaries.
    words = {split, object_type.lower(), words_of_type(object_type), *ALIASES.get(object_type, ())}
    if object_type.endswith("Sliced"):  # "AppleSliced" -> "apple slice", "slice of apple", "sliced apple"
        base = split.removesuffix(" sliced")
        words |= {f"{base} slice", f"slice of {base}", f"sliced {base}"}
    return sorted(w for w in words if w)


__all__ = [
    "ALIASES",
    "IN_RECEPTACLES",
    "PAST_VERBS",
    "STATE_SUFFIXES",
    "THOR_TYPES",
    "VERBS",
    "article",
    "camel_words",
    "clean_sentence",
    "long_summary",
    "object_type",
    "object_words",
    "past_step",
    "plural_words",
    "resolve_type",
    "step_of_past",
    "step_text",
    "type_words",
    "usable_sentence",
    "with_article",
    "words_of_type",
]
