"""Seen by a moment: "had you seen a <type> before you <step, in the past tense>?" ("before you
went to the sink basin").

The step is a plan step named once in the plan (not the first: before it there is no state).
"yes" where an instance of the type was in view in a state before the step's first one; "no"
only where the type was surely unseen in every earlier state (each instance placed and never
in or near the view before it; a type absent from the scene), and no type confusable with it
was seen before (a person who saw a cup may say they saw a mug). A type the step names is not
asked (you see the fridge you go to). A unit is one question keyed by the scene and its text, so
within a split every such question is a "yes" as often as a "no" in every scene: a furniture
type that the scene always has (and a type it never has) tells nothing, and neither does any
memory of the scene, its room type or the type (keying by room type alone left "yes iff the
scene has it" right on 0.68 of valid_seen).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

from qagen.corpus.confusable import base_type, confusable_with
from qagen.corpus.qtypes import QType
from qagen.corpus.questions import QA, CheckContext, Context, NoQuestion
from qagen.corpus.questions.base import EvidenceContext
from qagen.plumbing.qtypes import OWN_CAP, QTypeSpec
from qagen.plumbing.templates import Template
from qagen.plumbing.text import past_step, with_article, words_of_type

from .base import ExtendedType, Unit, flat
from .detail import NEVER

# The type's question: ``thing`` with its article, ``step`` in the past tense ("went to the sink").
QUESTION = Template("had you seen {thing} before you {step}?")
_STATE_SUFFIXES = ("Sliced", "Cracked")
# Candidates an episode offers before the split is balanced, at most, per answer: an episode has
# some 50 types times 8 steps, and the balance keeps only questions other episodes answer the
# other way, so a bounded random share of them is as good and keeps a train build short.
PER_EPISODE = 200


# A train build asks both of some 20,000 (type, step) pairs over a million times.
@lru_cache(maxsize=1 << 16)
def question(t: str, step: str) -> str:
    return QUESTION.text(thing=with_article(words_of_type(t)), step=past_step(step))


@lru_cache(maxsize=1 << 16)
def _named(t: str, step: str) -> bool:
    w = words_of_type(t)
    return f" {w} " in f" {step} " or any(f" {x} " in f" {w} " for x in step.split()[2:] if len(x) > 3)


def answer(d, seen_before: frozenset[str], t: str, k0: int) -> str | None:
    """"yes", "no" or None (not sure) for type ``t`` before state ``k0``; ``seen_before``: the
    types seen before it."""
    if d.type_first_seen(t) < k0:
        return "yes"
    if d.type_first_near(t) >= k0 and not _confused(t, seen_before):
        return "no"
    return None


def _confused(t: str, seen: frozenset[str], seen_base: frozenset[str] | None = None) -> bool:
    """Whether a type of ``seen`` is confusable with ``t`` (qagen.corpus.confusable.confusable,
    by set: it is asked of every candidate "no"); ``seen_base``: their base types, if known."""
    if confusable_with(t) & seen:
        return True
    if seen_base is None:
        seen_base = frozenset(base_type(u) for u in seen)
    return bool(confusable_with(base_type(t)) & seen_base)


def seen_before(d, types, k0: int) -> frozenset[str]:
    firsts = d.first_seen_by_type  # d.type_first_seen(t), without a call per type
    return frozenset(t for t in types if firsts.get(t, NEVER) < k0)


def seen_by_units(ctx: Context) -> list[Unit]:
    f, d, scene = ctx.facts, ctx.extra["detail"], ctx.visibility.scene_name
    types = sorted(t for t in set(ctx.priors.object_universe) | ctx.visibility.scene
                   if not t.endswith(_STATE_SUFFIXES))
    everything = set(types) | ctx.visibility.scene | ctx.visibility.seen  # what may confuse a "no"
    firsts = {t: d.type_first_seen(t) for t in everything}
    nears = {t: d.type_first_near(t) for t in types}
    by: dict[str, list[tuple[str, Any]]] = {"yes": [], "no": []}  # (type, step): a unit, made once kept
    for j, s in enumerate(f.steps):
        k0 = d.step_start(s.high_idx)
        if j == 0 or not f.unique_step(j) or not 0 < k0 < len(d.high_idx):
            continue
        before = frozenset(t for t in everything if firsts[t] < k0)
        before_base = frozenset(base_type(u) for u in before)
        for t in types:  # answer(d, before, t, k0), with the episode's firsts read once
            if _named(t, s.text):
                continue
            if firsts[t] < k0:
                by["yes"].append((t, s))
            elif nears[t] >= k0 and not _confused(t, before, before_base):
                by["no"].append((t, s))
    if not by["yes"] or not by["no"]:
        raise NoQuestion("no step named once with a type surely seen and one surely unseen before it")
    out = []
    for a in ("yes", "no"):
        for i in sorted(ctx.rng.permutation(len(by[a]))[:PER_EPISODE].tolist()):
            t, s = by[a][i]
            q = question(t, s.text)
            out.append(Unit((scene, q), a, (ctx.qa(q, a, (), (t,), s.high_idx),)))
    return out


def check_seen_by(r: dict[str, Any], c: CheckContext) -> str | None:
    (t,) = r["objects"]
    f, d = c.facts, c.detail
    j = next((i for i, s in enumerate(f.steps) if s.high_idx == r["high_idx"]), None)
    if j is None or not f.unique_step(j) or r["question"] != question(t, f.steps[j].text):
        return "question does not name a plan step named once, and its type"
    if _named(t, f.steps[j].text):
        return "the step names the type"
    k0 = d.step_start(r["high_idx"])
    types = set(c.priors.object_universe) | c.visibility.scene | c.visibility.seen
    got = answer(d, seen_before(d, types, k0), t, k0)
    if got is None:
        return f"whether {t} was seen before the step is not sure"
    return None if r["answer"] == got else f"answer should be {got!r}"


def evidence_seen_by(q: QA, c: EvidenceContext) -> tuple[int, ...]:
    """For a "yes", the states before the step where the type is in view; a "no" is a sure absence."""
    if q.answer != "yes":
        return ()
    k0 = c.states.high_idx.index(q.high_idx) if q.high_idx in c.states.high_idx else 0
    return tuple(k for k in c.states.seen_at.get(q.objects[0], ()) if k < k0)


SEEN_BY = ExtendedType(
    QType(QTypeSpec("seen_by", "temporal", "yes_no", objects=1, step="always", most=OWN_CAP,
                    evidence="seen_before_step"),
          flat(seen_by_units), check_seen_by, evidence=evidence_seen_by),
    seen_by_units, ("yes", "no"), (QUESTION,))
RECORDS = (SEEN_BY,)
