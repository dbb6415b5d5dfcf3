"""A split of the extended config on the shared executor: one task per (split, type), and one per
split for its episodes config rows.

Every type is drawn on its own: each episode's generator for it is the type's child of the
episode's seeded generator, and the split is balanced per type with its own seeded generator, so a
type's rows do not depend on which process drew them or on the other types. A task gets the
split's loaded episodes and replay detail through the executor's initializer (a forked worker
shares the parent's), and sends back only the rows it keeps: an Arrow table, small beside the
candidates it drew from (the seen_by type offers some 900,000 on train and keeps 49,818).
"""

from __future__ import annotations

import hashlib
from typing import Any

import pyarrow as pa

from qagen.corpus.episode_rows import episode_table
from qagen.corpus.generate import episode_rng
from qagen.corpus.questions import Context, NoQuestion
from qagen.corpus.questions.base import EvidenceContext
from qagen.corpus.rows import row_dict
from qagen.plumbing.schema import QA_ARROW_SCHEMA
from qagen.sources.ingest import read_frames

from . import CONFIG, TYPES
from .base import select

_work: dict[str, Any] = {}  # in a worker: per split its loaded episodes and detail (set by init_work)


def init_work(work: dict[str, Any]) -> None:
    global _work
    _work = work


def type_rows(split: str, ti: int) -> tuple[pa.Table, list[tuple[int, str]]]:
    """The rows type ``TYPES[ti]`` keeps of the split (sorted per episode by a seeded hash) and,
    per episode index, why it offered nothing."""
    se, details = _work["splits"][split], _work["details"][split]
    priors, seed, t = _work["priors"], _work["seed"], TYPES[ti]
    units, why = [], []
    for e, u in enumerate(se.usable):
        ep = u.episode
        rng = episode_rng(seed, f"{CONFIG}/{ep.episode_id}").spawn(len(TYPES))[ti]
        ctx = Context(u.facts, u.visibility, rng, t.record.cap(0), priors.room(u.visibility.room), None,
                      {"detail": details[ep.episode_id]}, qtype=t.name)
        try:
            units += [(e, x) for x in t.units(ctx)]
        except NoQuestion as no:
            why.append((e, no.reason))
    kept = select(units, t.classes, t.record.spec.most or 10, episode_rng(seed, f"{CONFIG}/{split}/{t.name}"))
    per_episode: dict[int, list] = {}
    for e, q in kept:
        per_episode.setdefault(e, []).append(q)
    rows = []
    for e, qs in sorted(per_episode.items()):
        ep = se.usable[e].episode
        # numbered in a seeded order that knows nothing of the answer: sorted by (question,
        # answer), k told the answer of a type with few rows per episode (object states: k of n
        # gave 0.62 on valid_seen)
        qs.sort(key=lambda q: hashlib.sha256(f"{seed}:{ep.episode_id}:{q.question}".encode()).digest())
        ev = EvidenceContext(se.usable[e].facts, se.states[ep.episode_id])
        rows += [row_dict(ep, q, k, t.record.evidence_states(q, ev)) for k, q in enumerate(qs)]
    return pa.Table.from_pylist(rows, schema=QA_ARROW_SCHEMA), why


def split_task(item: tuple[str, str, int]) -> Any:
    """``("type", split, i)``: :func:`type_rows`; ``("episodes", split, 0)``: the episodes config
    rows of every usable episode of the split (the build keeps those of the episodes asked)."""
    kind, split, ti = item
    if kind == "type":
        return type_rows(split, ti)
    return episode_table(_work["replay"], split, _work["splits"][split].usable,
                         read_frames(_work["replay"], split))


__all__ = ["init_work", "split_task", "type_rows"]
