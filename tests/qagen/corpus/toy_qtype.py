"""A question type that does not ship: everything a new type is, in one module and one record
(docs/extending.md walks through it).

"was your last step to <step>?": yes for the episode's last plan step, no for a step of the same
verb the episode did not do. The tests register :data:`RECORD` (``qagen.corpus.qtypes.registered``)
and take it through build, validate, audit, stats, the card, ``prompts --rule`` and ``score``.
Its name is written once, in its record; its question's words once, in :data:`QUESTION`.
"""

from __future__ import annotations

from qagen.corpus.qtypes import PriorFit, QType
from qagen.corpus.questions import QA, NoQuestion, step_negative
from qagen.corpus.questions.actions import evidence_named_step
from qagen.evaluate import readers
from qagen.plumbing.qtypes import OWN_CAP, QTypeSpec
from qagen.plumbing.templates import Template

QUESTION = Template("was your last step to {step}?")
PREFIX = "was your last step to "  # what the tests look for in a card's example row


def last_step_yes_no(ctx) -> list[QA]:
    last = ctx.facts.steps[-1]
    others = [t for t in ctx.priors.step_texts(last.verb) if step_negative(ctx.facts, t)]
    if not others:
        raise NoQuestion("no same-verb step the episode did not do")
    no = others[int(ctx.rng.integers(len(others)))]
    return [ctx.qa(QUESTION.text(step=last.text), "yes", high_idx=last.high_idx),
            ctx.qa(QUESTION.text(step=no), "no")]


def check_last_step_yes_no(r, c) -> str | None:
    slots = QUESTION.parse(r["question"])
    if slots is None:
        return "not a question of this type"
    if (slots["step"] == c.facts.steps[-1].text) != (r["answer"] == "yes"):
        return "the last step is not what the answer says"
    return None


def read_last_step(record, steps) -> str:
    """The reference reader's rule: "yes" when the step named is the last one the episode text
    shows (its words rebuilt from the actions; blind, no step: "no")."""
    slots = QUESTION.parse(record["question"])
    phrases = readers.plan_phrases(steps)
    return "yes" if slots and phrases and phrases[-1] == slots["step"] else "no"


if "last_step" not in readers.RULES:
    readers.add_rule("last_step", read_last_step)

RECORD = QType(
    QTypeSpec("last_step_yes_no", "action", "yes_no", step="some", most=OWN_CAP, evidence="named_step",
              reader="last_step"),
    last_step_yes_no, check_last_step_yes_no, PriorFit("step", 2), evidence_named_step,
)
