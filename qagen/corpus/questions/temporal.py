"""Temporal questions: what was done just before / just after a named step.

A step is only named when its converted text occurs once in the plan (otherwise "just before
you go to the countertop" has two answers); a human sentence only when, across the
episode's aligned annotations, it describes that one step. Answers are converted steps.
"""

from __future__ import annotations

from typing import Any

from qagen.plumbing.templates import Template

from .base import QA, CheckContext, Context, EvidenceContext, NoQuestion, attach

# The four types' question: written by the generators, read back by the check and the reference reader.
QUESTION = Template("what did you do just {when} you {step}?", {"when": ("before", "after")})


def _targets(ctx: Context, offset: int) -> list[int]:
    n = len(ctx.facts.steps)
    return [j for j in range(n) if 0 <= j + offset < n and ctx.facts.unique_step(j)]


def _simple(ctx: Context, when: str, offset: int) -> list[QA]:
    steps = ctx.facts.steps
    js = _targets(ctx, offset)
    if not js:
        raise NoQuestion(f"no step named once in the plan with a step {when} it")
    pick = sorted(ctx.rng.permutation(len(js))[: ctx.max_per_type].tolist()) if js else []
    return [ctx.qa(QUESTION.text(when=when, step=steps[j].text), steps[j + offset].text, (), (),
                   steps[j].high_idx) for j in (js[p] for p in pick)]


def _complex(ctx: Context, when: str, offset: int) -> list[QA]:
    facts = ctx.facts
    named = facts.named_steps
    taken = ctx.extra.get("taken", set())
    anns = sorted(facts.aligned)
    cands = []
    seen: set[str] = set()
    for j in _targets(ctx, offset):
        answer = facts.steps[j + offset].text
        for i in anns:
            s = facts.aligned[i][j]
            # a sentence that names exactly this step, and not already asked in simple words
            if s in seen:
                continue
            ns = named[s]
            if len(ns) == 1 and j in ns:
                q = QUESTION.text(when=when, step=s)
                if (q, answer) not in taken:
                    seen.add(s)
                    cands.append((j, i, q, answer))
    if not cands:
        raise NoQuestion(f"no sentence naming exactly one step with a step {when} it")
    order = ctx.rng.permutation(len(cands))[: ctx.max_per_type].tolist()
    return [ctx.qa(q, answer, (), (), facts.steps[j].high_idx, i)
            for j, i, q, answer in (cands[p] for p in order)]


def simple_just_before(ctx: Context) -> list[QA]:
    return _simple(ctx, "before", -1)


def complex_just_before(ctx: Context) -> list[QA]:
    return _complex(ctx, "before", -1)


def simple_just_after(ctx: Context) -> list[QA]:
    return _simple(ctx, "after", +1)


def complex_just_after(ctx: Context) -> list[QA]:
    return _complex(ctx, "after", +1)


# -- answer checks (``validate --replay``): one rule for the four types -------------------

def check_temporal(r: dict[str, Any], c: CheckContext) -> str | None:
    f, qt = c.facts, r["qtype"]
    p = QUESTION.parse(r["question"])
    j = next((i for i, s in enumerate(f.steps) if s.high_idx == r["high_idx"]), None)
    if p is None or j is None or not qt.endswith(p["when"]):
        return "question does not name a plan step"
    if not f.unique_step(j):
        return "named step's text occurs more than once in the plan"
    if qt.startswith("simple") and p["step"] != f.steps[j].text:
        return "question does not name that step"
    if qt.startswith("complex"):
        ann = f.aligned.get(r["annotation_idx"])
        if not ann or ann[j] != p["step"] or f.named_steps[p["step"]] != {j}:
            return "sentence does not name exactly that step"
    k = j - 1 if p["when"] == "before" else j + 1
    if not 0 <= k < len(f.steps):
        return "no such step"
    return None if r["answer"] == f.steps[k].text else f"answer should be {f.steps[k].text!r}"


def evidence_temporal(q: QA, c: EvidenceContext) -> tuple[int, ...]:
    """The states of the step the answer names: the plan step just before (after) the one
    ``high_idx`` names."""
    steps = c.facts.steps
    j = next((i for i, s in enumerate(steps) if s.high_idx == q.high_idx), None)
    k = None if j is None else j - 1 if q.qtype.endswith("before") else j + 1
    return c.states.step_states(steps[k].high_idx) if k is not None and 0 <= k < len(steps) else ()


# The module's types, one rule of check and evidence for the four.
RECORDS = tuple(attach(g, check_temporal, evidence_temporal)
                for g in (simple_just_before, complex_just_before, simple_just_after, complex_just_after))
