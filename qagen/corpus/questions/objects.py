"""Object questions: "was there a/an X?" and "was there a/an A or a/an B?".

Positives are the types the robot surely saw (:func:`object_positives`); negatives
(:func:`object_negatives`) are types plausible for the room that it surely did not see: types
of the episode's own scene that never came near the view, first (``IN_SCENE_WEIGHT``), and
types of other train scenes of the same room type; a type in neither state
(``Visibility.state``: uncertain) is never asked. Negatives are drawn in proportion to how
often each type is seen in train episodes of that room type, times a per-type factor, and
positives with per-type weights, both fitted per room type on train (``qagen.corpus.priors``) so
that within a room type every type is a "yes" about as often as a "no": neither the text nor
the room tells the answer. Each side is drawn with exactly the inclusion probabilities the
fit assumes (:func:`~qagen.corpus.questions.base.pps_sample`). Yes/no asks at most 35 % of an
episode's candidate negatives, and two when none is of its own scene (:func:`yes_no_negatives`),
either/or 40 % (:func:`either_or_negatives`), so that the weights, not a shortage of candidates,
decide which types are asked; both ask at most five pairs (``qagen.corpus.qtypes.OWN_CAP``).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from qagen.corpus.confusable import base_type, confusable, confusable_with
from qagen.corpus.visibility import SURELY_SEEN, Visibility
from qagen.plumbing.templates import Template
from qagen.plumbing.text import with_article, words_of_type

from .base import (
    QA,
    CheckContext,
    Context,
    EvidenceContext,
    NoQuestion,
    PriorFit,
    attach,
    balanced_first,
    pps_sample,
    shuffled,
)

# The questions of the two types, written by the generators and the checks alike.
THERE = Template("was there {thing}?")  # "a mug", "an apple"
EITHER = Template("was there {a} or {b}?")


@lru_cache(maxsize=4096)
def type_phrase(t: str) -> str:
    return words_of_type(t)


@lru_cache(maxsize=4096)
def _subphrases(phrase: str) -> frozenset[str]:
    w = phrase.split()
    return frozenset(" ".join(w[i:j]) for i in range(len(w)) for j in range(i + 1, len(w) + 1))


class _Universe:
    """A universe's types in order, each with a bit, and per type u the bits of the universe
    types a present u rules out as negatives: u itself, every type whose phrase contains, or is
    contained in, u's, and every type confusable with u (or whose base type is). Built once per
    universe (the rule masks on first use of each u)."""

    def __init__(self, universe: tuple[str, ...]):
        self.types = tuple(sorted(universe))
        self.bits = tuple(1 << i for i in range(len(self.types)))
        self._parts = [(type_phrase(t), _subphrases(type_phrase(t))) for t in self.types]
        self._masks: dict[str, int] = {}

    def rules_out(self, u: str) -> int:
        m = self._masks.get(u)
        if m is None:
            phrase, parts = type_phrase(u), _subphrases(type_phrase(u))
            partners = confusable_with(u)
            m = self._masks[u] = sum(
                b for t, b, (p, sub) in zip(self.types, self.bits, self._parts, strict=True)
                if t == u or p in parts or phrase in sub or t in partners or base_type(t) in partners)
        return m


@lru_cache(maxsize=16)
def _universe(universe: tuple[str, ...]) -> _Universe:
    return _Universe(universe)


# How much likelier a surely-unseen type of the episode's own scene is drawn as a negative
# than a type of another scene of the room type: a type of the scene is then a "yes" in some
# of its episodes and a "no" in others, so knowing the scene tells less (measured in
# docs/v2-negatives.md).
IN_SCENE_WEIGHT = 20.0


def object_negatives(vis: Visibility, universe) -> list[str]:
    """The episode's object negatives, sorted: the types of ``universe`` (the types seen in
    train episodes of the episode's room type, :attr:`qagen.corpus.priors.RoomPriors.object_universe`)
    the robot surely did not see, which are

    * types of its own scene whose every instance has a known position and none came within
      the widened visibility rule at any state (``Visibility.maybe_seen`` lists the others), and
    * types absent from its scene,

    less every type whose name contains or is contained in the name of a type it may have seen
    (no "was there a lamp?" → "no" beside a desk lamp, no "sink" beside a sink basin) and every
    type confusable with one it may have seen (:mod:`qagen.corpus.confusable`: no "cup" → "no" where
    a mug was in view).

    The one rule for object negatives: the generator draws from it, the priors fit balances
    against it, and ``validate --replay`` checks every "no" against it."""
    u = _universe(universe if isinstance(universe, tuple) else tuple(universe))
    out = 0
    rules_out = u.rules_out
    for t in vis.maybe_seen:  # the types not surely unseen (Visibility.state)
        out |= rules_out(t)
    return [t for t, b in zip(u.types, u.bits, strict=True) if not out & b]


def object_positives(vis: Visibility) -> list[str]:
    """The episode's object positives, sorted: the types it surely saw (``Visibility.seen``, the
    types whose ``Visibility.state`` is surely seen)."""
    return sorted(vis.seen)


def _draws(ctx: Context, qtype: str, cap: int, limit=None) -> tuple[list[str], list[str]]:
    """k positives and k negatives, k = min(cap, positives, ``limit(negatives, in-scene negatives)``)."""
    pri = ctx.priors
    if "objects" not in ctx.extra:  # shared by both object types of the episode
        vis = ctx.visibility
        ctx.extra["objects"] = object_positives(vis), object_negatives(vis, pri.object_universe)
    pos, neg = ctx.extra["objects"]
    if cap <= 0:
        raise NoQuestion("cap below one pair")
    if not pos:
        raise NoQuestion("no object type seen")
    if not neg:
        raise NoQuestion("no object type can be a negative")
    scene = ctx.visibility.scene
    k = min(cap, len(pos), len(neg) if limit is None else int(limit(len(neg), sum(t in scene for t in neg))))
    if k <= 0:
        raise NoQuestion("too few candidate negatives to draw from")
    ow = pri.object_weights.get(qtype, {})  # a type's weight (1.0 where none), read once
    pos_w = [ow.get(t, 1.0) for t in pos]
    nw = pri.object_neg_weights.get(qtype, {})  # a type without a fitted factor: 1
    neg_w = [pri.object_seen[t] * (IN_SCENE_WEIGHT if t in scene else 1.0) * nw.get(t, 1.0) for t in neg]
    return pps_sample(ctx.rng, pos, pos_w, k), pps_sample(ctx.rng, neg, neg_w, k)


# Object yes/no pairs an episode may ask when none of its candidate negatives is of its own
# scene: each of its "no" is then a type its scene does not hold, which a model that knows the
# scene answers without looking (docs/v4-counts.md).
OUT_OF_SCENE_PAIRS = 2
# The most of an episode's candidate negatives each object type may ask, in percent, rounded
# down in integers (so an int and an array of them give the same count): asking most of few
# candidates draws each whatever its fitted weight (yes_no_negatives, either_or_negatives say
# what each share was measured to do).
YES_NO_NEGATIVES_PERCENT = 35
EITHER_OR_NEGATIVES_PERCENT = 40


def yes_no_negatives(n, n_in):
    """How many "no" an episode with ``n`` candidate negatives, ``n_in`` of them of its own
    scene, may ask (ints or arrays alike): at most :data:`YES_NO_NEGATIVES_PERCENT` (35 %), and
    at most :data:`OUT_OF_SCENE_PAIRS` when ``n_in`` is 0.

    Asking most of few candidates draws each whatever its weight, and the fit cannot balance
    the types: a bathroom has 6–11 candidates, and asking five of them left its types 70 % one
    answer on train (docs/v2-negatives.md). Generator 3's negatives exclude every type an
    untrusted container may have hidden in view, so fewer are candidates; measured on
    valid_seen (README, "Leakage audit"), 45 % left the text-only baseline at 0.586 and 35 % at
    0.549, for 12 % fewer object yes/no rows. Generator 4's second limit took the scene
    baseline on valid_seen from 0.801 to 0.784, for 10 % fewer object yes/no rows."""
    share = np.asarray(n) * YES_NO_NEGATIVES_PERCENT // 100
    return np.where(np.asarray(n_in) > 0, share, np.minimum(share, OUT_OF_SCENE_PAIRS))


def either_or_negatives(n, n_in):
    """The same share for object either/or, at :data:`EITHER_OR_NEGATIVES_PERCENT` (40 %;
    without one the option prior per room type reached 0.623 and the text-only baseline 0.610
    on valid_seen; with it 0.579 and 0.566); its scene baseline (0.732) is under v2's, so
    ``n_in`` does not bound it."""
    return np.asarray(n) * EITHER_OR_NEGATIVES_PERCENT // 100


def object_yes_no(ctx: Context) -> list[QA]:
    half = ctx.max_per_type // 2
    yes, no = _draws(ctx, ctx.qtype, half, yes_no_negatives)
    qas = [ctx.qa(THERE.text(thing=with_article(type_phrase(t))), ans, objects=(t,))
           for ts, ans in ((yes, "yes"), (no, "no")) for t in ts]
    return shuffled(ctx.rng, qas)


def object_either_or(ctx: Context) -> list[QA]:
    # Half the cap, as yes/no: with up to ten pairs an episode asks about nearly every type it
    # saw, and a type seen in every episode of its room is then the answer whenever offered
    # (the option prior per room type scored .69 on valid_unseen; .45 with five).
    m = ctx.max_per_type // 2
    seen, absent = _draws(ctx, ctx.qtype, m, either_or_negatives)
    out = []
    for s, a, first in zip(seen, absent, balanced_first(ctx.rng, len(seen)), strict=True):
        opts = (s, a) if first else (a, s)
        words = tuple(type_phrase(t) for t in opts)
        q = EITHER.text(a=with_article(words[0]), b=with_article(words[1]))
        out.append(ctx.qa(q, type_phrase(s), choices=words, objects=opts))
    return out


# -- answer checks (``validate --replay``) ------------------------------------------------


def _is_negative(c: CheckContext, t: str) -> bool:
    return t in object_negatives(c.visibility, c.priors.object_universe)


def check_object_yes_no(r: dict[str, Any], c: CheckContext) -> str | None:
    (t,) = r["objects"]
    if r["question"] != THERE.text(thing=with_article(type_phrase(t))):
        return "question does not name its object"
    if r["answer"] == "yes" and c.visibility.state(t) != SURELY_SEEN:
        return f"{t} answered yes but not surely seen ({c.visibility.state(t)})"
    if r["answer"] == "no" and not _is_negative(c, t):
        return f"{t} answered no but is no object negative of this episode (maybe seen, or named like one)"
    return None


def check_object_either_or(r: dict[str, Any], c: CheckContext) -> str | None:
    words = [type_phrase(t) for t in r["objects"]]
    q = EITHER.text(a=with_article(words[0]), b=with_article(words[1]))
    if r["choices"] != words or r["question"] != q:
        return "choices/question do not match the objects"
    seen = [t for t in r["objects"] if t in c.visibility.seen]
    other = [t for t in r["objects"] if t not in c.visibility.seen]
    if len(seen) != 1 or r["answer"] != type_phrase(seen[0]):
        return f"expected exactly one seen option, got {seen}"
    if not _is_negative(c, other[0]):
        return f"{other[0]} is no object negative of this episode (maybe seen, or named like one)"
    if confusable(*r["objects"]):
        return f"{r['objects'][0]} and {r['objects'][1]} are confusable"
    return None


# -- evidence: the states where the "yes" object (the answer option) was surely seen ------


def evidence_object_yes_no(q: QA, c: EvidenceContext) -> tuple[int, ...]:
    return c.states.seen_at.get(q.objects[0], ()) if q.answer == "yes" else ()


def evidence_object_either_or(q: QA, c: EvidenceContext) -> tuple[int, ...]:
    seen = [t for t in q.objects if type_phrase(t) == q.answer]
    return c.states.seen_at.get(seen[0], ()) if seen else ()


# The module's types, in the records' order (:mod:`qagen.corpus.qtypes` collects them).
RECORDS = (
    attach(object_yes_no, check_object_yes_no, evidence_object_yes_no,
           PriorFit("object", 2, yes_no_negatives)),
    attach(object_either_or, check_object_either_or, evidence_object_either_or,
           PriorFit("object", 2, either_or_negatives)),
)
