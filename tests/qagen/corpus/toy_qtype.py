"""A question type that does not ship: everything a new type is, in one module and one record.

"was your last step to <step>?": yes for the episode's last plan step, no for a step of the same
verb the episode did not do. The tests register :data:`RECORD` (``qagen.corpus.qtypes.registered``)
and take it through build, validate, audit, stats and the card.
"""

from __future__ import annotations

from qagen.corpus.qtypes import PriorFit, QType
from qagen.corpus.questions import QA, NoQuestion, step_negative
from qagen.corpus.questions.actions import evidence_named_step
from qagen.plumbing.qtypes import OWN_CAP, QTypeSpec

PREFIX = "was your last step to "


def last_step_yes_no(ctx) -> list[QA]:
    last = ctx.facts.steps[-1]
    others = [t for t in ctx.priors.step_texts(last.verb) if step_negative(ctx.facts, t)]
    if not others:
        raise NoQuestion("no same-verb step the episode did not do")
    no = others[int(ctx.rng.integers(len(others)))]
    return [ctx.qa(f"{PREFIX}{last.text}?", "yes", high_idx=last.high_idx),
            ctx.qa(f"{PREFIX}{no}?", "no")]


def check_last_step_yes_no(r, c) -> str | None:
    text = r["question"][len(PREFIX):-1]
    if (text == c.facts.steps[-1].text) != (r["answer"] == "yes"):
        return "the last step is not what the answer says"
    return None


RECORD = QType(
    QTypeSpec("last_step_yes_no", "action", "yes_no", step="some", most=OWN_CAP, evidence="named_step"),
    last_step_yes_no, check_last_step_yes_no, PriorFit("step", 2), evidence_named_step,
)
