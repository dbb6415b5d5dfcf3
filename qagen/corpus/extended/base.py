"""What an extended question type is beyond a :class:`~qagen.corpus.qtypes.QType`: its candidates
come as *units* (the rows one sure fact gives: one question, or a pair asked both ways), each
with a balance key and an answer class, and the split, not the episode, is balanced.

Why per split: the nine balance yes/no within an episode and weight their draws with priors
fitted on train, which keeps their text-only baselines near chance. Counting needs 0, 1, 2 and 3
equally often per object type, and an order question's text (pick up before put down) tells its
answer unless the same question is answered the other way in another episode; neither can be
had one episode at a time. So :func:`select` keeps, per key (the room type and the question, or
the room type and the object type), as many units of every answer class as the rarest class
has: within a split no question string and no room type leans to an answer, and a text-only
or room-type baseline scores chance on it by construction.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from qagen.corpus.qtypes import QType
from qagen.corpus.questions import QA, Context
from qagen.plumbing.templates import Template


class Unit(NamedTuple):
    """The rows one sure fact of an episode gives, kept or dropped together."""

    key: Hashable  # balanced within: every answer class as often as the others
    answer: str  # the unit's answer class (one of its type's ``classes``)
    qas: tuple[QA, ...]


@dataclass(frozen=True)
class ExtendedType:
    record: QType  # the type's record, generator (every sure candidate, unbalanced) and check
    units: Callable[[Context], list[Unit]]
    classes: tuple[str, ...] | None  # the answer classes balanced per key; None: open answers, each key's own
    # the words of its questions: its generator writes each question with one of them, and its
    # check reads the question back with the same one
    templates: tuple[Template, ...]

    @property
    def name(self) -> str:
        return self.record.name


def flat(units_of: Callable[[Context], list[Unit]]) -> Callable[[Context], list[QA]]:
    """A QType generator from a unit generator: every sure candidate, one row each."""

    def generate(ctx: Context) -> list[QA]:
        return [q for u in units_of(ctx) for q in u.qas]

    generate.__name__ = getattr(units_of, "__name__", "generate")
    return generate


def select(units: list[tuple[int, Unit]], classes: tuple[str, ...] | None, cap: int,
           rng: np.random.Generator) -> list[tuple[int, QA]]:
    """The (episode index, QA) kept of a split's ``(episode index, unit)``: per key, groups of one
    unit of every class (units of the same class in random order), a group kept while none of its
    episodes has ``cap`` rows of the type yet; keys in random order so the cap favours none.
    With ``classes`` None (open answers) the classes of a key are the answers its units have: a key
    keeps as many rows of each answer, so neither the key (the question, the room) nor a prior over
    answers tells which (measured on releases/v6's take_out, kept unbalanced: the train majority of
    the question answered 0.185 of valid_unseen, three times a uniform guess among its answers)."""
    keys: dict[Hashable, int] = {}
    answers: dict[str, int] = {}
    codes = [(e, keys.setdefault(u.key, len(keys)), answers.setdefault(u.answer, len(answers)), len(u.qas))
             for e, u in units]
    e, k, a, n = (np.array(c, np.int64).reshape(-1) for c in zip(*codes, strict=True)) if codes else \
        (np.zeros(0, np.int64),) * 4
    return [(units[i][0], q) for i in balance(e, k, a, n, list(keys), list(answers), classes, cap, rng)
            for q in units[i][1].qas]


def balance(e: np.ndarray, k: np.ndarray, a: np.ndarray, n: np.ndarray, keys: list[Hashable],
            answers: list[str], classes: tuple[str, ...] | None, cap: int,
            rng: np.random.Generator) -> list[int]:
    """:func:`select` on units as arrays (per unit its episode index, its key's and its answer's
    codes into ``keys`` and ``answers``, and its number of questions): the numbers of the units
    kept, in the order kept. A train split's ~10^6 units as Python objects were some 400 MiB."""
    if not len(k):
        return []
    # per key, per answer, its units in their order
    order = np.lexsort((np.arange(len(k)), a, k))
    ks, ans = k[order], a[order]
    starts = np.flatnonzero(np.r_[True, (ks[1:] != ks[:-1]) | (ans[1:] != ans[:-1])])
    units = order.tolist()
    by_key: dict[int, dict[str, list[int]]] = {}
    for lo, hi, key, answer in zip(starts.tolist(), [*starts[1:].tolist(), len(units)], ks[starts].tolist(),
                                   ans[starts].tolist(), strict=True):
        by_key.setdefault(key, {})[answers[answer]] = units[lo:hi]
    ordered = sorted(by_key, key=lambda c: repr(keys[c]))
    e_of, n_of = e.tolist(), n.tolist()
    used: dict[int, int] = {}  # plain dicts: Counter's methods were most of a train split's 3.4 s
    kept: list[int] = []
    for ki in rng.permutation(len(ordered)).tolist():
        groups = by_key[ordered[ki]]
        if classes is None and len(groups) < 2:
            continue  # one answer only: the question would tell it
        lists = [groups.get(c, []) for c in (classes or sorted(groups))]
        # (a permutation of 0 or 1 items draws nothing: most keys of seen_by have one unit a class)
        lists = [lst if len(lst) < 2 else [lst[i] for i in rng.permutation(len(lst)).tolist()]
                 for lst in lists]
        for group in zip(*lists, strict=False):
            need: dict[int, int] = {}
            for u in group:
                need[e_of[u]] = need.get(e_of[u], 0) + n_of[u]
            if any(used.get(x, 0) + m > cap for x, m in need.items()):
                continue
            for x, m in need.items():
                used[x] = used.get(x, 0) + m
            kept += group
    return kept


__all__ = ["ExtendedType", "Unit", "balance", "flat", "select"]
