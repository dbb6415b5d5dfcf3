"""Order over the whole episode: "did you <A> before you <B, in the past tense>?" (asked both ways:
one yes, one no) and "which did you do first, <A> or <B>?" (the options in alphabetical order).

A and B are plan steps whose text occurs once in the plan, so each names one moment. A pair
is a unit keyed by the room type and the two texts: a split keeps as many episodes that did A
first as did B first, so no question leans to an answer and a pair whose order the text implies
(you pick a thing up before you put it down: :func:`text_implied`) is asked only where some
episode of the split did it the other way round. Keyed by the pair's :func:`shape` instead (its
verbs, and whether the steps share an object word) the valid splits keep 1,416 and 1,412 yes/no
rows, but the same pairs recur in train in their usual order and the question-majority baseline
reaches 0.78 and 0.83 (docs/extended-types.md).
"""

from __future__ import annotations

import re
from typing import Any

from qagen.corpus.qtypes import QType
from qagen.corpus.questions import QA, CheckContext, Context, NoQuestion
from qagen.corpus.questions.base import EvidenceContext
from qagen.plumbing.qtypes import OWN_CAP, QTypeSpec
from qagen.plumbing.templates import Template
from qagen.plumbing.text import past_step, step_of_past

from .base import ExtendedType, Unit, flat

# The two types' questions: written by the generators, read back by the checks and the evidence.
BEFORE = Template("did you {first} before you {last}?")  # ``last`` in the past tense ("went to")
FIRST = Template("which did you do first, {a} or {b}?")
FORWARD, BACKWARD = "forward", "backward"  # the alphabetically first text was done first, or last


def before(first: str, last: str) -> str:
    """"did you <first> before you <last>?", the second step in the past tense."""
    return BEFORE.text(first=first, last=past_step(last))


def before_steps(question: str) -> tuple[str, str] | None:
    """The two step texts a "did you A before you B?" names, B in the present again (None for
    another question)."""
    p = BEFORE.parse(question)
    last = step_of_past(p["last"]) if p is not None else None
    return (p["first"], last) if p is not None and last is not None else None


def _steps(question: str) -> tuple[str, str] | None:
    """The two step texts an order question names (None for another question)."""
    p = FIRST.parse(question)
    return before_steps(question) if p is None else (p["a"], p["b"])


def _pairs(ctx: Context) -> list[tuple[str, str, bool]]:
    """(X, Y, X done first) for every two steps named once in the plan, X < Y alphabetically."""
    f = ctx.facts
    once = [s for j, s in enumerate(f.steps) if f.unique_step(j)]
    out = []
    for i, a in enumerate(once):
        for b in once[i + 1:]:
            x, y = sorted((a.text, b.text))
            out.append((x, y, x == a.text))
    if not out:
        raise NoQuestion("fewer than two steps named once in the plan")
    return out


_VERB = re.compile(r"^(pick up|put|go to|open|close|heat|cool|clean|slice|toggle|turn on|turn off) (.*)$")
_FILLER = frozenset({"the", "a", "an", "in", "on", "to"})


def _verb_rest(text: str) -> tuple[str, frozenset[str]]:
    m = _VERB.match(text)
    verb, rest = (m[1], m[2]) if m else (text.split()[0], text)
    return verb, frozenset(rest.split()) - _FILLER


def shape(x: str, y: str) -> tuple[str, str, bool]:
    """The words of a pair that carry its typical order: both verbs and whether the two steps
    share an object word ("pick up the apple", "put the apple in the fridge": shared)."""
    (vx, wx), (vy, wy) = _verb_rest(x), _verb_rest(y)
    return vx, vy, bool(wx & wy)


def text_implied(a: str, b: str) -> bool:
    """Whether the order of two step texts follows from their words alone: the same object
    picked up in one and put, heated, cooled, cleaned or sliced in the other."""
    (va, wa), (vb, wb) = _verb_rest(a), _verb_rest(b)
    return bool(wa & wb) and "pick up" in (va, vb) and va != vb


def order_yes_no_units(ctx: Context) -> list[Unit]:
    room = ctx.visibility.room
    units = []
    for x, y, x_first in _pairs(ctx):
        first, last = (x, y) if x_first else (y, x)
        units.append(Unit((room, x, y), FORWARD if x_first else BACKWARD, (
            ctx.qa(before(first, last), "yes"),
            ctx.qa(before(last, first), "no"))))
    return units


def order_either_or_units(ctx: Context) -> list[Unit]:
    room = ctx.visibility.room
    return [Unit((room, x, y), FORWARD if x_first else BACKWARD,
                 (ctx.qa(FIRST.text(a=x, b=y), x if x_first else y, (x, y)),))
            for x, y, x_first in _pairs(ctx)]


def _position(c: CheckContext, text: str) -> int | None:
    f = c.facts
    js = [j for j, s in enumerate(f.steps) if s.text == text]
    return js[0] if len(js) == 1 else None


def check_order_yes_no(r: dict[str, Any], c: CheckContext) -> str | None:
    texts = before_steps(r["question"])
    if texts is None or r["question"] != before(*texts):
        return "question is not 'did you A before you B?'"
    a, b = _position(c, texts[0]), _position(c, texts[1])
    if a is None or b is None:
        return "a step the question names is not named once in the plan"
    want = "yes" if a < b else "no"
    return None if r["answer"] == want else f"answer should be {want!r}"


def check_order_either_or(r: dict[str, Any], c: CheckContext) -> str | None:
    p = FIRST.parse(r["question"])
    if p is None or list(r["choices"]) != [p["a"], p["b"]]:
        return "question is not 'which did you do first, A or B?' over its choices"
    a, b = _position(c, p["a"]), _position(c, p["b"])
    if a is None or b is None:
        return "a step the question names is not named once in the plan"
    want = p["a"] if a < b else p["b"]
    return None if r["answer"] == want else f"answer should be {want!r}"


def evidence_order(q: QA, c: EvidenceContext) -> tuple[int, ...]:
    """The states of both steps the question names (their order is the answer); a "no" has none,
    as every "no" of a release (the episodes check holds a "no" to be a sure absence)."""
    texts = _steps(q.question)
    if q.answer == "no":
        return ()
    steps = {s.text: s.high_idx for s in c.facts.steps}
    if texts is None or texts[0] not in steps or texts[1] not in steps:
        return ()
    return tuple(sorted(c.states.step_states(steps[texts[0]]) + c.states.step_states(steps[texts[1]])))


ORDER_YES_NO = ExtendedType(
    QType(QTypeSpec("order_yes_no", "temporal", "yes_no", most=OWN_CAP, evidence="two_steps"),
          flat(order_yes_no_units),
          check_order_yes_no, evidence=evidence_order),
    order_yes_no_units, (FORWARD, BACKWARD), (BEFORE,))
ORDER_EITHER_OR = ExtendedType(
    QType(QTypeSpec("order_either_or", "temporal", "either_or", most=OWN_CAP, evidence="two_steps"),
          flat(order_either_or_units),
          check_order_either_or, evidence=evidence_order),
    order_either_or_units, (FORWARD, BACKWARD), (FIRST,))
RECORDS = (ORDER_YES_NO, ORDER_EITHER_OR)
