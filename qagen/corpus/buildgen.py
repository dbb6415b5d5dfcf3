"""``qagen build``'s two parallel steps on the shared executor, each a plain function mapped
with :func:`qagen.plumbing.executor.map_items` (local processes or Ray):

* :func:`fit_and_pools`: each room type's priors fit and each split's sentence pools,
  independent tasks of one map (the fit is numpy, the pools plain Python: in one
  process they took 3.5 s of the build one after the other);
* :func:`generate_rows`: question generation over chunks of episodes.

Each worker gets what every task reads (the episodes; for generation the split pools and the
priors) once, through the executor's initializer; a chunk is (split, first, end) and comes
back as an Arrow batch of its rows with the reasons its episodes' types asked nothing. Every
episode has its own generator (seeded from the run seed and its id) and the rows are put in
question_id order afterwards, so neither the executor nor the number of workers can change a
byte.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

import pyarrow as pa

from qagen.corpus.questions.actions import room_pools
from qagen.plumbing.executor import map_items
from qagen.plumbing.schema import QA_ARROW_SCHEMA

from .counts import skip_counts
from .generate import episode_rng, generate_episode
from .load import UsableEpisode
from .prior_fit import fit_room, train_episodes
from .priors import Priors
from .qtypes import TABLE, register
from .questions import SentencePool
from .questions.base import EvidenceContext
from .rows import in_question_id_order, rows_batch, sort_by_question_id
from .visibility import EpisodeStates

CHUNK = 256  # episodes per task: ~30 tasks for the full corpus, enough to balance two workers
HELD_OUT = "episode held out (--holdout)"


@dataclass(frozen=True)
class GenParams:
    """What generation reads besides the episodes and the pools."""

    priors: Any  # qagen.corpus.priors.Priors
    seed: int
    max_per_type: int
    holdout: dict[str, set[str]]  # split → held-out episode ids / task paths (no summaries)


@dataclass(frozen=True)
class SplitRows:
    table: pa.Table  # in question_id order
    skipped: dict[str, dict[str, int]]  # qtype → reason → episodes


_work: dict[str, Any] = {}  # in a worker: what every chunk reads (set by _init)


def _init(work: dict[str, Any]) -> None:
    global _work
    _work = work
    # A type registered in the parent after import is unknown to a worker that did not fork
    # from it (spawned, or Ray's): registered here too, it is asked there as in the parent.
    for qt in work.get("qtypes", ()):
        if qt.name not in TABLE:
            register(qt)


def prepare_task(item: tuple[str, Any]) -> Any:
    """``("fit", room)``: the room type's priors fitted on its usable train episodes;
    ``("pools", split)``: the split's sentence pools per room type."""
    kind, key = item
    usable = _work["usable"]
    if kind == "fit":
        train = [u for u in usable["train"] if u.visibility.room == key]
        eps = train_episodes((u.facts for u in train), {u.episode.episode_id: u.visibility for u in train})
        return fit_room(eps, _work["max_per_type"])
    return room_pools(u.facts for u in usable[key])


def fit_and_pools(usable: dict[str, list[UsableEpisode]], max_per_type: int, priors: Priors | None,
                  *, executor: str = "local", workers: int | None = None,
                  progress: bool = False) -> tuple[Priors, dict[str, dict[int, SentencePool]]]:
    """The priors (fitted on ``usable["train"]`` per room type unless given) and per split its
    sentence pools per room type, as one map of independent tasks, one at a time and the largest
    first (train's pools, train's kitchens), so that two workers finish together."""
    rooms = Counter(u.visibility.room for u in usable["train"]) if priors is None else Counter()
    size = {("fit", r): n for r, n in rooms.items()} | {("pools", s): len(eps) for s, eps in usable.items()}
    items = sorted(size, key=lambda it: (-size[it], it))  # by episodes read, a task's cost
    try:
        done = map_items(prepare_task, items, workers=workers, executor=executor, desc="priors and pools",
                         progress=progress, chunksize=1, unit="tasks", initializer=_init,
                         initargs=({"usable": usable, "max_per_type": max_per_type,
                                    "qtypes": tuple(TABLE.values())},))
    finally:
        _init({})
    result = dict(zip(items, done, strict=True))
    if priors is None:
        priors = Priors(max_per_type, {r: result["fit", r] for r in sorted(rooms)})
    return priors, {s: result["pools", s] for s in usable}


def generate_chunk(item: tuple[str, int, int]) -> tuple[pa.RecordBatch, dict[str, dict[str, int]]]:
    """Rows of episodes ``first:end`` of a split (by id), with their evidence, and why their
    types asked nothing."""
    split, first, end = item
    g: GenParams = _work["params"]
    pool = _work["pools"][split]
    states = _work["states"][split]
    hold = g.holdout.get(split, set())
    episodes, skipped = [], []
    for ep, vis, facts in _work["usable"][split][first:end]:
        qas, why = generate_episode(ep, vis, episode_rng(g.seed, ep.episode_id), g.max_per_type,
                                    priors=g.priors, pool=pool, facts=facts)
        if ep.episode_id in hold or ep.task_path in hold:
            dropped = {q.qtype for _, q in qas if TABLE[q.qtype].category == "summary"}
            qas = [(k, q) for k, q in qas if q.qtype not in dropped]
            why = why | dict.fromkeys(dropped, HELD_OUT)
        kqs = in_question_id_order(qas)
        ev = EvidenceContext(facts, states[ep.episode_id])
        episodes.append((ep, kqs, [TABLE[q.qtype].evidence_states(q, ev) for _, q in kqs]))
        skipped.append(why)
    return rows_batch(episodes), skip_counts(skipped)


def generate_rows(usable: dict[str, list[UsableEpisode]], pools: dict[str, dict[int, SentencePool]],
                  params: GenParams, states: dict[str, dict[str, EpisodeStates]],
                  *, executor: str = "local", workers: int | None = None, progress: bool = False
                  ) -> dict[str, SplitRows]:
    """Per split, the rows of all its usable episodes (sorted by id) in question_id order;
    ``states``: per split, each episode's replay states (the rows' evidence)."""
    items = [(s, lo, min(lo + CHUNK, len(eps)))
             for s, eps in usable.items() for lo in range(0, len(eps), CHUNK)]
    try:
        done = map_items(generate_chunk, items, workers=workers, executor=executor, desc="generate",
                         progress=progress, chunksize=1, count=lambda it: it[2] - it[1],
                         initargs=({"usable": usable, "pools": pools, "params": params, "states": states,
                                    "qtypes": tuple(TABLE.values())},), initializer=_init)
    finally:
        _init({})  # an in-process run leaves nothing behind
    out = {}
    for s in usable:
        mine = [r for (split, _, _), r in zip(items, done, strict=True) if split == s]
        table = pa.Table.from_batches([b for b, _ in mine], schema=QA_ARROW_SCHEMA)
        skipped: Counter = Counter()
        for _, c in mine:
            skipped.update({(q, why): n for q, reasons in c.items() for why, n in reasons.items()})
        by_q: dict[str, dict[str, int]] = {}
        for (q, why), n in sorted(skipped.items()):
            by_q.setdefault(q, {})[why] = n
        out[s] = SplitRows(sort_by_question_id(table), by_q)
    return out


__all__ = ["CHUNK", "GenParams", "HELD_OUT", "SplitRows", "fit_and_pools", "generate_chunk", "generate_rows",
           "prepare_task"]
