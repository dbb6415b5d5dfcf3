"""Action questions: "did you {step}?", "did you {human sentence}?", "did you {A} or {B}?".

A negative is the same verb with other arguments, drawn by the train frequency of that step
and never something the episode did (plan step or low-level interaction). A complex
negative is a human sentence from another episode of the same split describing such a step.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from .base import QA, Context, EpisodeFacts, balanced_first, register, shuffled, weighted_order


@dataclass
class SentencePool:
    """The human step sentences of one split, for complex negatives."""

    by_text: dict[str, list[str]] = field(default_factory=dict)  # step text → sorted sentences
    described: dict[str, frozenset[str]] = field(default_factory=dict)  # sentence → step texts it names
    verb_of: dict[str, str] = field(default_factory=dict)  # step text → verb

    @classmethod
    def build(cls, facts: Iterable[EpisodeFacts]) -> SentencePool:
        return cls.from_parts([cls.part(facts)])

    @staticmethod
    def part(facts: Iterable[EpisodeFacts]) -> tuple[dict[str, tuple[str, ...]], dict[str, str]]:
        """What some episodes add to the pool: sentence → step texts it describes, step text →
        verb. Parts of disjoint episode sets merge (:meth:`from_parts`) into the same pool as
        one :meth:`build` over all of them."""
        desc: dict[str, set[str]] = {}
        verb_of: dict[str, str] = {}
        for f in facts:
            for sents in f.aligned.values():
                for step, s in zip(f.steps, sents, strict=True):
                    desc.setdefault(s, set()).add(step.text)
                    verb_of[step.text] = step.verb
        return {s: tuple(v) for s, v in desc.items()}, verb_of

    @classmethod
    def from_parts(cls, parts: Iterable[tuple[dict[str, tuple[str, ...]], dict[str, str]]]) -> SentencePool:
        desc: dict[str, tuple[str, ...]] = {}
        verb_of: dict[str, str] = {}
        for d, v in parts:
            verb_of.update(v)
            if not desc:
                desc = dict(d)
                continue
            for s, texts in d.items():
                old = desc.get(s)
                desc[s] = texts if old is None else tuple(set(old).union(texts))
        by_text: dict[str, list[str]] = {}
        for s, texts in desc.items():
            for t in texts:
                if t in by_text:
                    by_text[t].append(s)
                else:
                    by_text[t] = [s]
        for sents in by_text.values():
            sents.sort()  # each text's sentences in sorted order, as if appended in sorted order
        return cls(dict(sorted(by_text.items())), {s: frozenset(v) for s, v in desc.items()}, verb_of)

    _cdf: dict = field(default_factory=dict, repr=False)

    def step_cdf(self, verb: str, priors) -> tuple[list[str], list[float]]:
        """The pool's step texts of a verb and their cumulative train counts."""
        key = (verb, id(priors))
        if key not in self._cdf:
            texts = [t for t in self.by_text if self.verb_of[t] == verb]
            self._cdf[key] = (texts, np.cumsum([priors.step_count(t) for t in texts], dtype=float).tolist())
        return self._cdf[key]


def _positive_texts(ctx: Context, qtype: str) -> list[tuple[str, int, str]]:
    """Distinct plan step texts (text, first high_idx, verb) in weighted random order."""
    first: dict[str, tuple[int, str]] = {}
    for s in ctx.facts.steps:
        first.setdefault(s.text, (s.high_idx, s.verb))
    items = [(t, hi, v) for t, (hi, v) in first.items()]
    sw = ctx.priors.step_weights.get(qtype, {})  # what step_pos_weight reads, without a call per step
    return weighted_order(ctx.rng, items, [sw.get(t, 1.0) for t, _, _ in items])


class _Negatives:
    """Same-verb step texts the episode did not do, drawn without replacement by train frequency.

    Draws by inverse CDF and rejects what the episode did or already drew: the candidates are
    thousands, the rejections a handful, so this never sorts the candidate list."""

    def __init__(self, ctx: Context, cdf):
        self.ctx, self.cdf, self.used = ctx, cdf, set()

    def next(self, verb: str) -> str | None:
        texts, cum = self.cdf(verb)
        if not texts:
            return None
        done, used, draw = self.ctx.facts.done, self.used, self.ctx.rng.random
        top, last = cum[-1], len(texts) - 1
        for _ in range(64):
            # bisect_right on the list is np.searchsorted(side="right") without numpy's per-call cost
            t = texts[min(bisect_right(cum, draw() * top), last)]
            if t not in done and t not in used:
                used.add(t)
                return t
        # Nearly everything rejected (a tiny candidate set): fall back to an exact draw.
        rest = [t for t in texts if t not in done and t not in self.used]
        if not rest:
            return None
        t = weighted_order(self.ctx.rng, rest, [self.ctx.priors.step_count(x) for x in rest])[0]
        self.used.add(t)
        return t


def _pairs(ctx: Context, qtype: str, k: int) -> list[tuple[tuple[str, int, str], str]]:
    neg = _Negatives(ctx, ctx.priors.step_cdf)
    out = []
    for pos in _positive_texts(ctx, qtype):
        if len(out) == k:
            break
        n = neg.next(pos[2])
        if n is not None:
            out.append((pos, n))
    return out


@register("simple_action_yes_no")
def simple_action_yes_no(ctx: Context) -> list[QA]:
    qas = []
    for (text, hi, _), negative in _pairs(ctx, "simple_action_yes_no", ctx.max_per_type // 2):
        qas.append(QA("simple_action_yes_no", f"did you {text}?", "yes", high_idx=hi))
        qas.append(QA("simple_action_yes_no", f"did you {negative}?", "no"))
    return shuffled(ctx.rng, qas)


@register("simple_action_either_or")
def simple_action_either_or(ctx: Context) -> list[QA]:
    pairs = _pairs(ctx, "simple_action_either_or", ctx.max_per_type)
    out = []
    for ((text, hi, _), negative), first in zip(pairs, balanced_first(ctx.rng, len(pairs)), strict=True):
        opts = (text, negative) if first else (negative, text)
        out.append(QA("simple_action_either_or", f"did you {opts[0]} or {opts[1]}?", text, choices=opts,
                      high_idx=hi))
    return out


def _sentence_for(ctx: Context, pool: SentencePool, text: str, own: frozenset[str], used: set[str],
                  taken: set) -> str | None:
    """A uniformly drawn sentence describing ``text`` that names nothing this episode did and is
    neither one of its own sentences nor one already used."""
    sents = pool.by_text[text]
    described, done = pool.described, ctx.facts.done

    def ok(s: str) -> bool:
        return (s not in own and s not in used and described[s].isdisjoint(done)
                and (f"did you {s}?", "no") not in taken)

    integers, n = ctx.rng.integers, len(sents)
    for _ in range(16):  # rejection first: "go to the countertop" has thousands of sentences
        s = sents[int(integers(n))]
        if ok(s):
            return s
    rest = [s for s in sents if ok(s)]
    return rest[int(ctx.rng.integers(len(rest)))] if rest else None


@register("complex_action_yes_no")
def complex_action_yes_no(ctx: Context) -> list[QA]:
    pool: SentencePool | None = ctx.pool
    facts = ctx.facts
    if pool is None or not facts.aligned:
        return []
    own = facts.sentences
    taken = ctx.extra.get("taken", set())
    k = ctx.max_per_type // 2
    cands = [(j, i) for i in sorted(facts.aligned) for j in range(len(facts.steps))]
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
        if sent in used or (f"did you {sent}?", "yes") in taken:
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
        qas.append(QA("complex_action_yes_no", f"did you {sent}?", "yes", high_idx=step.high_idx,
                      annotation_idx=i))
        qas.append(QA("complex_action_yes_no", f"did you {negative}?", "no"))
    return shuffled(ctx.rng, qas)


__all__ = ["SentencePool"]
