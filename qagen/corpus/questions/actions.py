"""Action questions: "did you {step}?", "did you {human sentence}?", "did you {A} or {B}?".

A negative is the same verb with other arguments, drawn by the frequency of that step in
train episodes of the episode's room type (its :class:`~qagen.corpus.priors.RoomPriors`; for the simple
types times a fitted per-step factor, so that each step is a "yes" about as often as a "no") and
never something the episode did (plan step or low-level interaction: :func:`step_negative`). A
complex negative is a human sentence from another episode of the same split and room type
describing such a step (:func:`sentence_negative`). Complex questions use only sentences that
name their step's object or a confusable partner (:func:`names_step`): "go to the counter"
may describe a walk to a stove too, and "pick it up" names nothing.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from qagen.corpus.confusable import names_type
from qagen.plumbing.templates import Template

from .base import (
    QA,
    CheckContext,
    Context,
    EpisodeFacts,
    EvidenceContext,
    NoQuestion,
    PriorFit,
    attach,
    balanced_first,
    shuffled,
    weighted_order,
)

# The questions of the three types: written by the generators, read back by the checks.
DID = Template("did you {step}?")  # a plan step's words (simple) or an annotator's sentence (complex)
EITHER = Template("did you {a} or {b}?")


@dataclass
class SentencePool:
    """The human step sentences of one split, for complex negatives."""

    by_text: dict[str, list[str]] = field(default_factory=dict)  # step text → sorted sentences
    described: dict[str, frozenset[str]] = field(default_factory=dict)  # sentence → step texts it names
    verb_of: dict[str, str] = field(default_factory=dict)  # step text → verb
    named: dict[str, frozenset[str]] = field(default_factory=dict)  # sentence → the step objects it names

    @classmethod
    def build(cls, facts: Iterable[EpisodeFacts]) -> SentencePool:
        """The pool of these episodes' sentences that name their step's object."""
        return cls.of_named(named_sentences(facts))

    @classmethod
    def of_named(cls, named_steps: Iterable[tuple[str, str, str, str]]) -> SentencePool:
        """The pool of :func:`named_sentences` (of consecutive parts of the episodes, joined in
        their order: the same pool as of the whole)."""
        desc: dict[str, set[str]] = {}
        named: dict[str, set[str]] = {}
        verb_of: dict[str, str] = {}
        for s, text, obj, verb in named_steps:
            desc.setdefault(s, set()).add(text)
            named.setdefault(s, set()).add(obj)
            verb_of[text] = verb
        by_text: dict[str, list[str]] = {}
        for s in sorted(desc):
            for t in desc[s]:
                by_text.setdefault(t, []).append(s)
        return cls(dict(sorted(by_text.items())), {s: frozenset(v) for s, v in desc.items()}, verb_of,
                   {s: frozenset(v) for s, v in named.items()})

    def names(self, sentence: str, step) -> bool:
        """:func:`names_step` of a sentence of the pool's own episodes for its step, as the pool
        found it (a sentence the pool does not hold names nothing)."""
        return step.args[0] in self.named.get(sentence, ())

    _cdf: dict = field(default_factory=dict, repr=False)

    def step_cdf(self, verb: str, priors) -> tuple[list[str], list[float]]:
        """The pool's step texts of a verb and their cumulative train counts."""
        key = (verb, id(priors))
        if key not in self._cdf:
            texts = [t for t in self.by_text if self.verb_of[t] == verb]
            self._cdf[key] = (texts, np.cumsum([priors.step_count(t) for t in texts], dtype=float).tolist())
        return self._cdf[key]


def named_sentences(facts: Iterable[EpisodeFacts]) -> list[tuple[str, str, str, str]]:
    """(sentence, step text, step object, verb) of each human step sentence of these episodes that
    names its step's object (:func:`names_step`), in the episodes' order."""
    return [(s, step.text, step.args[0], step.verb) for f in facts for sents in f.aligned.values()
            for step, s in zip(f.steps, sents, strict=True) if names_step(s, step)]


def room_named_sentences(facts: Iterable[EpisodeFacts]) -> dict[int, list[tuple[str, str, str, str]]]:
    """:func:`named_sentences` per room type (what :func:`room_pools` pools)."""
    by_room: dict[int, list[EpisodeFacts]] = {}
    for f in facts:
        by_room.setdefault(f.episode.room, []).append(f)
    return {r: named_sentences(fs) for r, fs in sorted(by_room.items())}


def room_pools(facts: Iterable[EpisodeFacts]) -> dict[int, SentencePool]:
    """A split's sentence pools, one per room type: a complex negative comes from the room."""
    return room_pools_of([room_named_sentences(facts)])


def room_pools_of(parts: Iterable[dict[int, list[tuple[str, str, str, str]]]]) -> dict[int, SentencePool]:
    """:func:`room_pools` of a split from :func:`room_named_sentences` of its consecutive parts."""
    by_room: dict[int, list[tuple[str, str, str, str]]] = {}
    for part in parts:
        for r, named in part.items():
            by_room.setdefault(r, []).extend(named)
    return {r: SentencePool.of_named(v) for r, v in sorted(by_room.items())}


@lru_cache(maxsize=1 << 18)
def _names(sentence: str, obj: str) -> bool:
    return names_type(sentence, obj)


def names_step(sentence: str, step) -> bool:
    """Whether a human sentence for a plan step names the step's object (its first argument)
    or a type confusable with it: the sentences complex questions may use."""
    return _names(sentence, step.args[0])


def step_negative(facts: EpisodeFacts, text: str) -> bool:
    """May step ``text`` be a negative of this episode? Only when the episode never did it,
    in its plan or at the low level (the generators, the priors fit and the checks apply this)."""
    return text not in facts.done


def sentence_negative(facts: EpisodeFacts, sentence: str, describes: frozenset[str] | set[str]) -> bool:
    """May a human ``sentence`` (describing the step texts ``describes``) be a complex negative
    of this episode? Not one of its own sentences, and naming nothing it did."""
    return sentence not in facts.sentences and all(step_negative(facts, t) for t in describes)


def _positive_texts(ctx: Context, qtype: str) -> list[tuple[str, int, str]]:
    """Distinct plan step texts (text, first high_idx, verb) in weighted random order."""
    first: dict[str, tuple[int, str]] = {}
    for s in ctx.facts.steps:
        first.setdefault(s.text, (s.high_idx, s.verb))
    items = [(t, hi, v) for t, (hi, v) in first.items()]
    sw = ctx.priors.step_weights.get(qtype, {})  # a step's weight (1.0 where none), read once
    return weighted_order(ctx.rng, items, [sw.get(t, 1.0) for t, _, _ in items])


class _Negatives:
    """Same-verb step texts the episode did not do, drawn without replacement by train frequency.

    Draws by inverse CDF and rejects what the episode did or already drew: the candidates are
    thousands, the rejections a handful, so this never sorts the candidate list."""

    def __init__(self, ctx: Context, cdf, qtype: str | None = None):
        self.ctx, self.cdf, self.used, self.qtype = ctx, cdf, set(), qtype

    def next(self, verb: str) -> str | None:
        texts, cum = self.cdf(verb)
        if not texts:
            return None
        done, used, draw = self.ctx.facts.done, self.used, self.ctx.rng.random
        top, last = cum[-1], len(texts) - 1
        for _ in range(64):
            # bisect_right on the list is np.searchsorted(side="right") without numpy's per-call cost
            t = texts[min(bisect_right(cum, draw() * top), last)]
            if t not in done and t not in used:  # step_negative, inlined: this runs ~10^6 times
                used.add(t)
                return t
        # Nearly everything rejected (a tiny candidate set): fall back to an exact draw.
        rest = [t for t in texts if step_negative(self.ctx.facts, t) and t not in self.used]
        if not rest:
            return None
        pri = self.ctx.priors
        t = weighted_order(self.ctx.rng, rest, [pri.step_count(x) * pri.step_neg_weight(self.qtype, x)
                                                for x in rest])[0]
        self.used.add(t)
        return t


def _pairs(ctx: Context, qtype: str, k: int) -> list[tuple[tuple[str, int, str], str]]:
    neg = _Negatives(ctx, lambda verb: ctx.priors.step_cdf(verb, qtype), qtype)
    out = []
    for pos in _positive_texts(ctx, qtype):
        if len(out) == k:
            break
        n = neg.next(pos[2])
        if n is not None:
            out.append((pos, n))
    return out


def _no_pairs(k: int) -> NoQuestion:
    return NoQuestion("cap below one pair" if k <= 0 else "no same-verb step the episode did not do")


def simple_action_yes_no(ctx: Context) -> list[QA]:
    qas = []
    k = ctx.max_per_type // 2
    pairs = _pairs(ctx, ctx.qtype, k)  # draws even for k == 0: the order of draws is v1's
    if not pairs:
        raise _no_pairs(k)
    for (text, hi, _), negative in pairs:
        qas.append(ctx.qa(DID.text(step=text), "yes", high_idx=hi))
        qas.append(ctx.qa(DID.text(step=negative), "no"))
    return shuffled(ctx.rng, qas)


def simple_action_either_or(ctx: Context) -> list[QA]:
    pairs = _pairs(ctx, ctx.qtype, ctx.max_per_type)
    if not pairs:
        raise _no_pairs(ctx.max_per_type)
    out = []
    for ((text, hi, _), negative), first in zip(pairs, balanced_first(ctx.rng, len(pairs)), strict=True):
        opts = (text, negative) if first else (negative, text)
        out.append(ctx.qa(EITHER.text(a=opts[0], b=opts[1]), text, choices=opts,
                      high_idx=hi))
    return out


def _sentence_for(ctx: Context, pool: SentencePool, text: str, own: frozenset[str], used: set[str],
                  taken: set) -> str | None:
    """A uniformly drawn sentence describing ``text`` that names nothing this episode did and is
    neither one of its own sentences nor one already used."""
    sents = pool.by_text[text]
    described, done = pool.described, ctx.facts.done

    def ok(s: str) -> bool:  # sentence_negative, with own and done at hand
        return (s not in own and s not in used and described[s].isdisjoint(done)
                and (DID.text(step=s), "no") not in taken)

    integers, n = ctx.rng.integers, len(sents)
    for _ in range(16):  # rejection first: "go to the countertop" has thousands of sentences
        s = sents[int(integers(n))]
        if ok(s):
            return s
    rest = [s for s in sents if ok(s)]
    return rest[int(ctx.rng.integers(len(rest)))] if rest else None


def complex_action_yes_no(ctx: Context) -> list[QA]:
    pool: SentencePool | None = ctx.pool
    facts = ctx.facts
    if pool is None:
        raise NoQuestion("no sentence pool")
    if not facts.aligned:
        raise NoQuestion("no annotation as long as the plan")
    own = facts.sentences
    taken = ctx.extra.get("taken", set())
    k = ctx.max_per_type // 2
    # The episode's own sentences are in its pool (its split's, of its room type).
    cands = [(j, i) for i in sorted(facts.aligned) for j in range(len(facts.steps))
             if pool.names(facts.aligned[i][j], facts.steps[j])]
    if not cands:
        raise NoQuestion("no annotation sentence names its step's object")
    sw = ctx.priors.step_weights.get("simple_action_yes_no", {})
    step_w = [sw.get(s.text, 1.0) for s in facts.steps]
    w = [step_w[j] for j, _ in cands]
    neg = _Negatives(ctx, lambda verb: pool.step_cdf(verb, ctx.priors))
    qas: list[QA] = []
    used: set[str] = set()
    for j, i in weighted_order(ctx.rng, cands, w):
        if len(qas) == 2 * k:
            break
        sent = facts.aligned[i][j]
        if sent in used or (DID.text(step=sent), "yes") in taken:
            continue
        step = facts.steps[j]
        negative = None
        while negative is None:
            text = neg.next(step.verb)
            if text is None:
                break
            negative = _sentence_for(ctx, pool, text, own, used, taken)
        if negative is None:
            continue
        used.update((sent, negative))
        qas.append(ctx.qa(DID.text(step=sent), "yes", high_idx=step.high_idx,
                      annotation_idx=i))
        qas.append(ctx.qa(DID.text(step=negative), "no"))
    if not qas:
        raise NoQuestion("no step with a negative sentence")
    return shuffled(ctx.rng, qas)


# -- answer checks (``validate --replay``) ------------------------------------------------


def _plan_step(r: dict[str, Any], c: CheckContext) -> int | None:
    return next((j for j, s in enumerate(c.facts.steps) if s.high_idx == r["high_idx"]), None)


def check_simple_action_yes_no(r: dict[str, Any], c: CheckContext) -> str | None:
    m = DID.parse(r["question"])
    if m is None:
        return "question is not 'did you …?'"
    if r["answer"] == "yes":
        j = _plan_step(r, c)
        named = j is not None and c.facts.steps[j].text == m["step"]
        return None if named else "yes, but not the plan step named"
    return None if step_negative(c.facts, m["step"]) else f"'{m['step']}' was done, answered no"


def check_complex_action_yes_no(r: dict[str, Any], c: CheckContext) -> str | None:
    m = DID.parse(r["question"])
    if m is None:
        return "question is not 'did you …?'"
    s = m["step"]
    if r["answer"] == "yes":
        j = _plan_step(r, c)
        ann = c.facts.aligned.get(r["annotation_idx"])
        if j is None or not ann or ann[j] != s:
            return "sentence is not that annotation's step"
        return None if names_step(s, c.facts.steps[j]) else "sentence does not name its step's object"
    eps, described = c.sentences.get(s, (set(), set()))
    if not eps - {c.facts.episode_id}:
        return "negative sentence comes from no other episode of the split and room type naming its object"
    if not sentence_negative(c.facts, s, described):
        return "negative sentence describes something this episode did"
    return None


def check_simple_action_either_or(r: dict[str, Any], c: CheckContext) -> str | None:
    ch, a = r["choices"], r["answer"]
    if len(ch) != 2 or r["question"] != EITHER.text(a=ch[0], b=ch[1]):
        return "question does not match its choices"
    other = ch[1] if a == ch[0] else ch[0]
    if a not in {s.text for s in c.facts.steps} or not step_negative(c.facts, other):
        return "answer is not the plan step, or the other option was done"
    return None


def evidence_named_step(q: QA, c: EvidenceContext) -> tuple[int, ...]:
    """The states of the plan step a "yes" (or an either/or answer) names; () for a "no", a step
    the episode never did."""
    return () if q.answer == "no" else c.states.step_states(q.high_idx)



__all__ = ["SentencePool", "evidence_named_step", "named_sentences", "names_step", "room_named_sentences",
           "room_pools", "room_pools_of", "sentence_negative",
           "step_negative"]


# The module's types, in the records' order (:mod:`qagen.corpus.qtypes` collects them).
RECORDS = (
    attach(simple_action_yes_no, check_simple_action_yes_no, evidence_named_step, PriorFit("step", 2)),
    # complex yes/no draws its positives with simple_action_yes_no's step weights
    attach(complex_action_yes_no, check_complex_action_yes_no, evidence_named_step),
    attach(simple_action_either_or, check_simple_action_either_or, evidence_named_step, PriorFit("step", 1)),
)
