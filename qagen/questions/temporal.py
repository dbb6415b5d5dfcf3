"""Temporal questions: what was done just before / just after a named step.

A step is only named when its converted text occurs once in the plan (otherwise "just before
you go to the countertop" has two answers); a human sentence only when, across the
episode's aligned annotations, it describes that one step. Answers are converted steps.
"""

from __future__ import annotations

from .base import QA, Context, register

_PHRASE = {"before": "what did you do just before you {}?", "after": "what did you do just after you {}?"}


def _targets(ctx: Context, offset: int) -> list[int]:
    n = len(ctx.facts.steps)
    return [j for j in range(n) if 0 <= j + offset < n and ctx.facts.unique_step(j)]


def _simple(ctx: Context, qtype: str, when: str, offset: int) -> list[QA]:
    steps = ctx.facts.steps
    js = _targets(ctx, offset)
    pick = sorted(ctx.rng.permutation(len(js))[: ctx.max_per_type].tolist()) if js else []
    phrase = _PHRASE[when]
    return [QA(qtype, phrase.format(steps[j].text), steps[j + offset].text, (), (), steps[j].high_idx)
            for j in (js[p] for p in pick)]


def _complex(ctx: Context, qtype: str, when: str, offset: int) -> list[QA]:
    facts = ctx.facts
    named = facts.named_steps
    taken = ctx.extra.get("taken", set())
    phrase = _PHRASE[when]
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
                q = phrase.format(s)
                if (q, answer) not in taken:
                    seen.add(s)
                    cands.append((j, i, q, answer))
    order = ctx.rng.permutation(len(cands))[: ctx.max_per_type].tolist() if cands else []
    return [QA(qtype, q, answer, (), (), facts.steps[j].high_idx, i)
            for j, i, q, answer in (cands[p] for p in order)]


@register("simple_just_before")
def simple_just_before(ctx: Context) -> list[QA]:
    return _simple(ctx, "simple_just_before", "before", -1)


@register("complex_just_before")
def complex_just_before(ctx: Context) -> list[QA]:
    return _complex(ctx, "complex_just_before", "before", -1)


@register("simple_just_after")
def simple_just_after(ctx: Context) -> list[QA]:
    return _simple(ctx, "simple_just_after", "after", +1)


@register("complex_just_after")
def complex_just_after(ctx: Context) -> list[QA]:
    return _complex(ctx, "complex_just_after", "after", +1)
