"""Counting: "how many <types> did you see?", answered 0, 1, 2 or 3 (the plural:
:func:`~qagen.plumbing.text.plural_words`).

Asked of a type only where every instance the replay knows of is sure
(:meth:`~qagen.corpus.extended.detail.EpisodeDetail.count_seen`): seen, or placed and never near
the view; a type without a known position, or with one instance only near the view, has no sure
count. Types absent from the scene count 0. The types are those of the room type's universe and
of the scene, less state-change types (slices) and types the plan slices (their count changes
as the episode goes). A unit is one question keyed by the room type and the object type, so a
split asks each (room type, type) 0, 1, 2 and 3 times alike (IQA's counting answers).
"""

from __future__ import annotations

from typing import Any

from qagen.corpus.qtypes import QType
from qagen.corpus.questions import QA, CheckContext, Context, NoQuestion
from qagen.corpus.questions.base import EvidenceContext
from qagen.plumbing.qtypes import OWN_CAP, QTypeSpec
from qagen.plumbing.templates import Template
from qagen.plumbing.text import plural_words

from .base import ExtendedType, Unit, flat

ANSWERS = ("0", "1", "2", "3")
_STATE_SUFFIXES = ("Sliced", "Cracked")
# The type's question, the object type's plural in ``things``.
QUESTION = Template("how many {things} did you see?")


def question(t: str) -> str:
    return QUESTION.text(things=plural_words(t))


def countable(ctx_types, facts) -> list[str]:
    sliced = {s.args[0] for s in facts.steps if s.verb == "SliceObject"}
    return sorted(t for t in ctx_types if not t.endswith(_STATE_SUFFIXES) and t.lower() not in sliced)


def count_units(ctx: Context) -> list[Unit]:
    d = ctx.extra["detail"]
    room = ctx.visibility.room
    out = []
    for t in countable(set(ctx.priors.object_universe) | ctx.visibility.scene, ctx.facts):
        n = d.count_seen(t)
        if n is not None and n <= 3:
            out.append(Unit((room, t), str(n), (ctx.qa(question(t), str(n), (), (t,)),)))
    if not out:
        raise NoQuestion("no type whose every instance is surely seen or surely unseen")
    return out


def check_count(r: dict[str, Any], c: CheckContext) -> str | None:
    (t,) = r["objects"]
    if r["question"] != question(t):
        return "question does not name its object type"
    if t not in countable({t}, c.facts):
        return "a state-change type, or one the plan slices"
    n = c.detail.count_seen(t)
    if n is None:
        return f"an instance of {t} is uncertain: no sure count"
    return None if r["answer"] == str(n) else f"answer should be {n}"


def evidence_count(q: QA, c: EvidenceContext) -> tuple[int, ...]:
    """The states where an instance of the type is in view (none for a count of 0)."""
    return c.states.seen_at.get(q.objects[0], ()) if q.answer != "0" else ()


COUNT = ExtendedType(
    QType(QTypeSpec("count", "object", "count", objects=1, most=OWN_CAP, evidence="seen"),
          flat(count_units), check_count,
          evidence=evidence_count),
    count_units, ANSWERS, (QUESTION,))
RECORDS = (COUNT,)
