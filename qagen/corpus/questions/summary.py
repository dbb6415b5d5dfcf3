"""Summary prompts: the annotators' task description, and the narrated plan."""

from __future__ import annotations

from typing import Any

from .base import QA, CheckContext, Context, EvidenceContext, NoQuestion, attach

SHORT_PROMPT = "summarize what you did."
LONG_PROMPT = "narrate what you did."


def short_summary(ctx: Context) -> list[QA]:
    if not ctx.facts.summaries:
        raise NoQuestion("no usable task description")
    return [ctx.qa(SHORT_PROMPT, desc, annotation_idx=i)
            for i, desc in ctx.facts.summaries[: ctx.max_per_type]]


def long_summary(ctx: Context) -> list[QA]:
    return [ctx.qa(LONG_PROMPT, ctx.facts.long_summary)] if ctx.max_per_type > 0 else []


def check_short_summary(r: dict[str, Any], c: CheckContext) -> str | None:
    ok = (r["annotation_idx"], r["answer"]) in set(c.facts.summaries)
    return None if ok else "not that annotation's task description"


def check_long_summary(r: dict[str, Any], c: CheckContext) -> str | None:
    return None if r["answer"] == c.facts.long_summary else "not the plan narrated"


def evidence_whole_episode(q: QA, c: EvidenceContext) -> tuple[int, ...]:
    """A summary tells the whole episode: every state supports it."""
    return c.states.every_state


RECORDS = (attach(short_summary, check_short_summary, evidence_whole_episode),
           attach(long_summary, check_long_summary, evidence_whole_episode))
