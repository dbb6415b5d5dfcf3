"""Confusable names: which object types ALFRED's annotators call by each other's words.

People describing a step of a plan name its object in their own words: "pick up the cup" for
a Mug, "grab the knife" for a ButterKnife. A question "did you see a cup?" is then ambiguous
where a Mug was seen, and "did you pick up the mug or the cup?" has no clear answer. This
module measures such pairs from the train annotations, ships them in
``qagen/data/confusable.json`` and answers, for the generator:

- ``confusable_with(type)`` — the types confusable with ``type`` (symmetric);
- ``names_type(sentence, type)`` — whether a sentence names ``type`` or a confusable partner.

**Words of a type**: ``qagen.plumbing.text.type_words`` (the type name split into words, the
generator's name for it, and the names annotators use, e.g. *keys* for KeyChain), as whole
words, singular or plural. A type whose every match lies inside a longer match of another
type does not count ("knife" inside "butter knife").

**The rule** (``measure``), over every train step whose object is manipulated (every plan
action but GotoLocation; its object is the first argument), each sentence the step's aligned
annotations (as many high_descs as plan steps) give it:

1. ``n(T)``: sentences of steps with object T; ``own(T)``: those naming T itself.
2. For another type U (not one of the step's other arguments, not a state variant of T such
   as AppleSliced for Apple, and not a *place*: a type that is a receptacle or a GotoLocation
   destination in train and never picked up), ``a`` = share of the sentences *not* naming T
   that name U, ``b`` = share of the sentences naming T that name U.
3. T is *named as* U when U stands in for T's name, not beside it: at least
   ``MIN_SENTENCES`` sentences name U without T, the excess ``(a - b) · (n - own) / n`` (the
   share of all T sentences that use U's name beyond how often U is mentioned anyway) is at
   least ``MIN_EXCESS``, and ``b ≤ MAX_BESIDE · a`` (a location is mentioned whether or not the
   object is named: "the cup on the counter"; a substitute almost never beside the own name).
4. T and U are confusable when T is named as U or U as T.

The thresholds were set once by reading the ranked list (a clear drop after the substitutes;
over-including costs a few negatives, under-including leaves ambiguous questions).
"""

from __future__ import annotations

import re
from collections import Counter, defaultdict
from collections.abc import Iterable
from functools import lru_cache
from importlib import resources
from typing import Any

import orjson

from qagen.plumbing.text import STATE_SUFFIXES, THOR_TYPES, resolve_type, type_words
from qagen.sources.episode import Episode

CONFUSABLE_VERSION = 1
MIN_SENTENCES = 20
MIN_EXCESS = 0.05
MAX_BESIDE = 1 / 3
_TOKEN = re.compile(r"[a-z0-9]+")
_DATA = "data/confusable.json"


def _plural_forms(phrase: str) -> set[str]:
    p = " ".join(_TOKEN.findall(phrase.lower()))
    return {p, p + "s", p + "es"} if p else set()


@lru_cache(maxsize=1)
def _lexicon() -> dict[str, list[tuple[tuple[str, ...], str]]]:
    """first word → (word form as a token tuple, type) for every type's word forms."""
    out: dict[str, list[tuple[tuple[str, ...], str]]] = defaultdict(list)
    for t in THOR_TYPES:
        for form in sorted({tuple(f.split()) for w in type_words(t) for f in _plural_forms(w)}):
            out[form[0]].append((form, t))
    return dict(out)


def named_types(sentence: str) -> set[str]:
    """Types whose words occur in ``sentence`` (longest match wins; see the module doc)."""
    tokens = _TOKEN.findall(sentence.lower())
    lex = _lexicon()
    spans = []  # (start, end, type) of every match
    for i, tok in enumerate(tokens):
        forms = lex.get(tok)
        if forms:
            for form, t in forms:
                n = len(form)
                if n == 1 or tuple(tokens[i : i + n]) == form:
                    spans.append((i, i + n, t))
    if len(spans) < 2:
        return {t for _, _, t in spans}
    # A match strictly inside a longer match of another type does not count.
    return {t for i, j, t in spans
            if not any(u != t and a <= i and j <= b and b - a > j - i for a, b, u in spans)}


@lru_cache(maxsize=4096)
def base_type(t: str) -> str:
    for suf in STATE_SUFFIXES:
        if t.endswith(suf) and len(t) > len(suf):
            return t[: -len(suf)]
    return t


def _aligned_steps(ep: Episode):
    """(object type, other argument types, sentence) for each manipulation step and annotation."""
    steps = ep.steps
    for ann in ep.annotations:
        if len(ann.high_descs) != len(steps):
            continue
        for step, sentence in zip(steps, ann.high_descs, strict=True):
            if step.action == "GotoLocation" or not step.args or not step.args[0]:
                continue
            t = resolve_type(step.args[0])
            if t is not None:
                yield t, {resolve_type(a) for a in step.args[1:] if a}, sentence


def measure(episodes: Iterable[Episode]) -> dict[str, Any]:
    """The confusable pairs of some (train) episodes, with the counts behind them."""
    n: Counter[str] = Counter()
    own: Counter[str] = Counter()
    without: dict[str, Counter[str]] = defaultdict(Counter)
    beside: dict[str, Counter[str]] = defaultdict(Counter)
    picked: set[str] = set()
    places: set[str] = set()
    n_eps = 0
    for ep in episodes:
        n_eps += 1
        for h in ep.steps:
            args = [resolve_type(a) for a in h.args if a]
            if h.action == "PickupObject" and args:
                picked.add(args[0])
            elif h.action == "GotoLocation" and args:
                places.add(args[0])
            elif h.action == "PutObject" and len(args) > 1:
                places.add(args[1])
        for t, others, sentence in _aligned_steps(ep):
            names = named_types(sentence)
            n[t] += 1
            counts = beside[t] if t in names else without[t]
            own[t] += t in names
            counts.update(names - others - {t})
    places = {p for p in places if p is not None} - picked
    directed = []
    for t in sorted(n):
        rest = n[t] - own[t]
        for u, k in sorted(without[t].items()):
            if u in places or base_type(u) == base_type(t):
                continue
            a = k / rest
            b = beside[t][u] / own[t] if own[t] else 0.0
            excess = (a - b) * rest / n[t]
            if k >= MIN_SENTENCES and excess >= MIN_EXCESS and b <= MAX_BESIDE * a:
                directed.append(
                    {
                        "type": t,
                        "named_as": u,
                        "sentences": k,
                        "without_own": round(a, 4),
                        "beside_own": round(b, 4),
                        "excess": round(excess, 4),
                    }
                )
    pairs = sorted({tuple(sorted((d["type"], d["named_as"]))) for d in directed})
    return {
        "version": CONFUSABLE_VERSION,
        "rule": {
            "min_sentences": MIN_SENTENCES,
            "min_excess": MIN_EXCESS,
            "max_beside": round(MAX_BESIDE, 4),
            "steps": "every plan action but GotoLocation; object = first argument",
        },
        "counts": {
            "episodes": n_eps,
            "sentences": sum(n.values()),
            "sentences_naming_own_type": sum(own.values()),
            "per_type": {t: {"sentences": n[t], "own_name": own[t]} for t in sorted(n)},
        },
        "places": sorted(places),
        "directed": directed,
        "pairs": [list(p) for p in pairs],
    }


@lru_cache(maxsize=1)
def _shipped() -> dict[str, frozenset[str]]:
    data = orjson.loads(resources.files("qagen").joinpath(_DATA).read_bytes())
    return partners(data["pairs"])


def partners(pairs: Iterable[Iterable[str]]) -> dict[str, frozenset[str]]:
    """type → its confusable types, from a list of pairs (symmetric)."""
    out: dict[str, set[str]] = defaultdict(set)
    for a, b in pairs:
        out[a].add(b)
        out[b].add(a)
    return {t: frozenset(v) for t, v in out.items()}


def confusable_with(object_type: str) -> frozenset[str]:
    """The types annotators name with ``object_type``'s words or it with theirs (shipped data).

    A state variant is its base type ("AppleSliced" → Apple's partners)."""
    table = _shipped()
    return table.get(object_type, table.get(base_type(object_type), frozenset()))


def confusable(a: str, b: str) -> bool:
    return b in confusable_with(a) or base_type(b) in confusable_with(base_type(a))


def names_type(sentence: str, object_type: str) -> bool:
    """Whether ``sentence`` names ``object_type`` (or its base type) or a confusable partner.

    ``object_type`` may be a plan argument ("butterknife")."""
    # Longest match over every type, so "butter knife" names ButterKnife (and, as its
    # partner, Knife) but never Knife alone; "slice of apple" names Apple through AppleSliced.
    wanted = _wanted(object_type)
    return any(base_type(u) in wanted for u in named_types(sentence))


@lru_cache(maxsize=4096)
def _wanted(object_type: str) -> frozenset[str]:
    """The base types whose words name ``object_type``: its own and its partners'."""
    t = resolve_type(object_type) or object_type
    return frozenset(base_type(u) for u in (t, *confusable_with(t)))
