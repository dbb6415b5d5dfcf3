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

from collections import defaultdict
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
    by_key: dict[Hashable, dict[str, list[tuple[int, Unit]]]] = defaultdict(lambda: defaultdict(list))
    for e, u in units:
        by_key[u.key][u.answer].append((e, u))
    keys = sorted(by_key, key=repr)
    used: dict[int, int] = {}  # plain dicts: Counter's methods were most of a train split's 3.4 s
    kept: list[tuple[int, QA]] = []
    for ki in rng.permutation(len(keys)).tolist():
        groups = by_key[keys[ki]]
        if classes is None and len(groups) < 2:
            continue  # one answer only: the question would tell it
        lists = [groups.get(c, []) for c in (classes or sorted(groups))]
        lists = [[lst[i] for i in rng.permutation(len(lst)).tolist()] for lst in lists]
        for group in zip(*lists, strict=False):
            need: dict[int, int] = {}
            for e, u in group:
                need[e] = need.get(e, 0) + len(u.qas)
            if any(used.get(e, 0) + n > cap for e, n in need.items()):
                continue
            for e, n in need.items():
                used[e] = used.get(e, 0) + n
            kept += [(e, q) for e, u in group for q in u.qas]
    return kept


__all__ = ["ExtendedType", "Unit", "flat", "select"]
