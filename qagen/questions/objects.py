"""Object questions: "was there a/an X?" and "was there a/an A or a/an B?".

Positives are types the robot saw; negatives are types absent from the scene altogether,
drawn in proportion to how often each type is seen in train episodes. Positives are drawn
with per-type weights fitted on train (``qagen.priors``) so that every type is a "yes" about
as often as a "no": a blind model cannot learn that common types mean "yes".
"""

from __future__ import annotations

from functools import lru_cache

from ..text import with_article, words_of_type
from ..visibility import Visibility
from .base import QA, Context, balanced_first, register, shuffled, weighted_order


@lru_cache(maxsize=4096)
def type_phrase(t: str) -> str:
    return words_of_type(t)


@lru_cache(maxsize=4096)
def _subphrases(phrase: str) -> frozenset[str]:
    w = phrase.split()
    return frozenset(" ".join(w[i:j]) for i in range(len(w)) for j in range(i + 1, len(w) + 1))


class _Universe:
    """A universe's types in order, each with a bit, and per type u the bits of the universe
    types a present u rules out as negatives: u itself and every type whose phrase contains,
    or is contained in, u's. Built once per universe (the rule masks on first use of each u)."""

    def __init__(self, universe: tuple[str, ...]):
        self.types = tuple(sorted(universe))
        self.bits = tuple(1 << i for i in range(len(self.types)))
        self._parts = [(type_phrase(t), _subphrases(type_phrase(t))) for t in self.types]
        self._masks: dict[str, int] = {}

    def rules_out(self, u: str) -> int:
        m = self._masks.get(u)
        if m is None:
            phrase, parts = type_phrase(u), _subphrases(type_phrase(u))
            m = self._masks[u] = sum(
                b for t, b, (p, sub) in zip(self.types, self.bits, self._parts, strict=True)
                if t == u or p in parts or phrase in sub)
        return m


@lru_cache(maxsize=16)
def _universe(universe: tuple[str, ...]) -> _Universe:
    return _Universe(universe)


def object_candidates(vis: Visibility, universe) -> tuple[list[str], list[str]]:
    """(positives, negatives): seen types, and universe types absent from the scene whose name
    neither contains nor is contained in a present type's name (no "was there a lamp?" → "no"
    beside a desk lamp, no "sink" beside a sink basin)."""
    u = _universe(universe if isinstance(universe, tuple) else tuple(universe))
    out = 0
    rules_out = u.rules_out
    for t in vis.scene | vis.seen:
        out |= rules_out(t)
    return sorted(vis.seen), [t for t, b in zip(u.types, u.bits, strict=True) if not out & b]


def _draws(ctx: Context, qtype: str, k_of) -> tuple[list[str], list[str]]:
    pri = ctx.priors
    if "objects" not in ctx.extra:  # shared by both object types of the episode
        ctx.extra["objects"] = object_candidates(ctx.visibility, pri.object_universe)
    pos, neg = ctx.extra["objects"]
    k = k_of(len(pos), len(neg))
    if k <= 0:
        return [], []
    ow = pri.object_weights.get(qtype, {})  # what object_pos_weight reads, without a call per type
    pos_w = [ow.get(t, 1.0) for t in pos]
    neg_w = [pri.object_seen[t] for t in neg]
    return weighted_order(ctx.rng, pos, pos_w)[:k], weighted_order(ctx.rng, neg, neg_w)[:k]


@register("object_yes_no")
def object_yes_no(ctx: Context) -> list[QA]:
    half = ctx.max_per_type // 2
    yes, no = _draws(ctx, "object_yes_no", lambda p, n: min(half, p, n))
    qas = [QA("object_yes_no", f"was there {with_article(type_phrase(t))}?", ans, objects=(t,))
           for ts, ans in ((yes, "yes"), (no, "no")) for t in ts]
    return shuffled(ctx.rng, qas)


@register("object_either_or")
def object_either_or(ctx: Context) -> list[QA]:
    m = ctx.max_per_type
    seen, absent = _draws(ctx, "object_either_or", lambda p, n: min(m, p, n))
    out = []
    for s, a, first in zip(seen, absent, balanced_first(ctx.rng, len(seen)), strict=True):
        opts = (s, a) if first else (a, s)
        words = tuple(type_phrase(t) for t in opts)
        q = f"was there {with_article(words[0])} or {with_article(words[1])}?"
        out.append(QA("object_either_or", q, type_phrase(s), choices=words, objects=opts))
    return out
