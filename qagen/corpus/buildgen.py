"""``qagen build``'s parallel steps on the shared executor, each a plain function mapped with
:func:`qagen.plumbing.executor.map_items` (local processes or Ray), over chunks of a split's
episodes (rows ``lo:hi`` of :class:`~qagen.corpus.load.SplitTables`, by id):

* :func:`scan_splits`: which episodes are usable (and why the others are not), what the priors
  fit reads of train's (:class:`~qagen.corpus.prior_fit.FitInput`) and each split's named step
  sentences, the sentence pools' input;
* :func:`fit_and_pools`: each room type's priors fit (one task a room type) and the pools;
* :func:`generate_rows`: question generation, the rows of the episodes config and the counts
  of object states.

No process holds a split as Python objects: the parent reads each split's tables once as Arrow,
the workers fork with them (through the executor's initializer) and load a chunk's episodes at a
time; what comes back is compact (the scans, Arrow batches of rows). Every episode has its own
generator (seeded from the run seed and its id) and the rows are put in question_id order
afterwards, so neither the executor, the chunking nor the number of workers can change a byte.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, NamedTuple

import pyarrow as pa

from qagen.corpus.questions.actions import room_named_sentences, room_pools_of
from qagen.plumbing.executor import iter_items
from qagen.plumbing.ipc import pack, unpack
from qagen.plumbing.schema import EPISODE_ARROW_SCHEMA, QA_ARROW_SCHEMA

from .counts import skip_counts
from .episode_rows import EpisodeShards, episode_rows
from .generate import episode_rng, generate_episode
from .load import SplitTables
from .prior_fit import FitInput, fit_episodes, fit_room
from .priors import Priors
from .qtypes import TABLE, register
from .questions import SentencePool
from .questions.base import EvidenceContext
from .rows import in_question_id_order, rows_batch, sort_by_question_id
from .visibility import STATES

CHUNK = 256  # episodes per task: ~30 tasks for the full corpus, enough to balance two workers
HELD_OUT = "episode held out (--holdout)"


@dataclass(frozen=True)
class GenParams:
    """What generation reads besides the episodes and the pools."""

    priors: Any  # qagen.corpus.priors.Priors
    seed: int
    max_per_type: int
    holdout: dict[str, set[str]]  # split → held-out episode ids / task paths (no summaries)


class RoomOf(NamedTuple):
    """A usable episode's scene and room type (what ``build.named_rooms`` reads)."""

    episode_id: str
    scene: str
    room: int
    room_type: Any  # the source's (Episode.room_type), or UNSET


@dataclass
class SplitScan:
    """What the scan of a split's episodes found."""

    excluded: list[dict[str, str]]  # sorted by (task_path, episode_id), as SplitEpisodes.excluded
    rooms: list[RoomOf]  # per usable episode, by id
    fit: dict[int, list[FitInput]]  # train's usable episodes per room type ({} unless fitted)
    named: list[dict[int, list]]  # per chunk, room_named_sentences of its usable episodes

    @property
    def usable(self) -> int:
        return len(self.rooms)


@dataclass(frozen=True)
class SplitRows:
    table: pa.Table  # in question_id order
    skipped: dict[str, dict[str, int]]  # qtype → reason → episodes
    episodes: pa.Table | None  # the episodes config's rows, in (episode_id, state_idx) order (None: written)
    object_states: dict[str, int]  # per state, the object types in it, summed over the usable episodes


_work: dict[str, Any] = {}  # in a worker: what every chunk reads (set by _init)


def _init(work: dict[str, Any]) -> None:
    global _work
    _work = work
    # A type registered in the parent after import is unknown to a worker that did not fork
    # from it (spawned, or Ray's): registered here too, it is asked there as in the parent.
    for qt in work.get("qtypes", ()):
        if qt.name not in TABLE:
            register(qt)


def _chunks(tables: dict[str, SplitTables]) -> list[tuple[str, int, int]]:
    return [(s, lo, min(lo + CHUNK, len(t))) for s, t in tables.items() for lo in range(0, len(t), CHUNK)]


def _map(fn, items, desc: str, work: dict[str, Any], executor: str, workers: int | None, progress: bool,
         **kw) -> Iterator:
    """``fn`` of each item on the executor, the results in order as they come (``iter_items``)."""
    try:
        yield from iter_items(fn, items, workers=workers, executor=executor, desc=desc, progress=progress,
                              chunksize=1, initializer=_init,
                              initargs=(work | {"qtypes": tuple(TABLE.values())},), **kw)
    finally:
        _init({})  # an in-process run leaves nothing behind


def scan_task(item: tuple[str, int, int]) -> tuple[list, list[RoomOf], list[FitInput], dict[int, list]]:
    """A chunk's excluded episodes, its usable ones' rooms, their fit inputs (train, when fitted)
    and their named step sentences per room type."""
    split, lo, hi = item
    se = _work["tables"][split].chunk(lo, hi).load(states=False)
    rooms = [RoomOf(ep.episode_id, ep.scene, ep.room, ep.room_type) for ep, _, _ in se.usable]
    fit = [FitInput.of(f, v) for _, v, f in se.usable] if split in _work["fit"] else []
    return se.excluded, rooms, fit, room_named_sentences(f for _, _, f in se.usable)


def scan_splits(tables: dict[str, SplitTables], *, fit: bool, executor: str = "local",
                workers: int | None = None, progress: bool = False) -> dict[str, SplitScan]:
    """Per split, :class:`SplitScan` of its episodes (``fit``: with train's fit inputs)."""
    items = _chunks(tables)
    done = _map(scan_task, items, "scan", {"tables": tables, "fit": {"train"} if fit else set()},
                executor, workers, progress, count=lambda it: it[2] - it[1])
    out = {s: SplitScan([], [], {}, []) for s in tables}
    for (s, _, _), (excluded, rooms, inputs, named) in zip(items, done, strict=True):
        sc = out[s]
        sc.excluded += excluded
        sc.rooms += rooms
        sc.named.append(named)
        for i in inputs:
            sc.fit.setdefault(i.visibility.room, []).append(i)
    for sc in out.values():
        sc.excluded.sort(key=lambda x: (x["task_path"], x["episode_id"]))
    return out


def fit_task(item: tuple[int, list[FitInput]]) -> Any:
    """A room type's priors, fitted on its usable train episodes."""
    _, inputs = item
    return fit_room(fit_episodes(inputs), _work["max_per_type"])


def fit_and_pools(scans: dict[str, SplitScan], max_per_type: int, priors: Priors | None,
                  *, executor: str = "local", workers: int | None = None,
                  progress: bool = False) -> tuple[Priors, dict[str, dict[int, SentencePool]]]:
    """The priors (fitted on train's scan per room type, one task each and the largest first, unless
    given) and per split its sentence pools per room type."""
    if priors is None:
        rooms = sorted(scans["train"].fit.items(), key=lambda it: (-len(it[1]), it[0]))
        done = _map(fit_task, rooms, "priors", {"max_per_type": max_per_type}, executor, workers, progress,
                    unit="room types")
        fitted = {r: f for (r, _), f in zip(rooms, list(done), strict=True)}
        priors = Priors(max_per_type, {r: fitted[r] for r in sorted(fitted)})
    return priors, {s: room_pools_of(sc.named) for s, sc in scans.items()}


def generate_chunk(item: tuple[str, int, int]
                   ) -> tuple[bytes, dict[str, dict[str, int]], bytes, dict[str, int]]:
    """Rows of a chunk's usable episodes, with their evidence (packed: ``qagen.plumbing.ipc``), why
    their types asked nothing, their rows of the episodes config (packed) and their object states'
    counts."""
    split, lo, hi = item
    g: GenParams = _work["params"]
    pool = _work["pools"][split]
    chunk = _work["tables"][split].chunk(lo, hi)
    se = chunk.load()
    hold = g.holdout.get(split, set())
    episodes, skipped = [], []
    totals = dict.fromkeys(STATES, 0)
    for ep, vis, facts in se.usable:
        qas, why = generate_episode(ep, vis, episode_rng(g.seed, ep.episode_id), g.max_per_type,
                                    priors=g.priors, pool=pool, facts=facts)
        if ep.episode_id in hold or ep.task_path in hold:
            dropped = {q.qtype for _, q in qas if TABLE[q.qtype].category == "summary"}
            qas = [(k, q) for k, q in qas if q.qtype not in dropped]
            why = why | dict.fromkeys(dropped, HELD_OUT)
        kqs = in_question_id_order(qas)
        ev = EvidenceContext(facts, se.states[ep.episode_id])
        episodes.append((ep, kqs, [TABLE[q.qtype].evidence_states(q, ev) for _, q in kqs]))
        skipped.append(why)
        for k, n in vis.state_counts(g.priors.room(vis.room).object_universe).items():
            totals[k] += n
    ep_rows = episode_rows(chunk.states, split, se.usable, chunk.frames())
    return pack(rows_batch(episodes)), skip_counts(skipped), pack(ep_rows), totals


def generate_rows(tables: dict[str, SplitTables], pools: dict[str, dict[int, SentencePool]],
                  params: GenParams, *, episodes: dict[str, EpisodeShards] | None = None,
                  executor: str = "local", workers: int | None = None, progress: bool = False
                  ) -> dict[str, SplitRows]:
    """Per split, the rows of all its usable episodes (sorted by id) in question_id order, their
    episodes config rows and object states' counts. ``episodes``: per split, where its episodes
    config rows are written as they come (then not kept: ``SplitRows.episodes`` is None)."""
    items = _chunks(tables)
    done = _map(generate_chunk, items, "generate", {"tables": tables, "pools": pools, "params": params},
                executor, workers, progress, count=lambda it: it[2] - it[1])
    batches: dict[str, list] = {s: [] for s in tables}
    kept: dict[str, list[pa.Table]] = {s: [] for s in tables}
    skipped: dict[str, Counter] = {s: Counter() for s in tables}
    totals = {s: dict.fromkeys(STATES, 0) for s in tables}
    for (s, _, _), (batch, c, ep_rows, t) in zip(items, done, strict=True):
        batches[s].append(unpack(batch))
        (episodes[s].add if episodes is not None else kept[s].append)(unpack(ep_rows))
        skipped[s].update({(q, why): n for q, reasons in c.items() for why, n in reasons.items()})
        for k, n in t.items():
            totals[s][k] += n
    out = {}
    for s in tables:
        by_q: dict[str, dict[str, int]] = {}
        for (q, why), n in sorted(skipped[s].items()):
            by_q.setdefault(q, {})[why] = n
        eps = None if episodes is not None else (
            pa.concat_tables(kept[s]) if kept[s] else EPISODE_ARROW_SCHEMA.empty_table())
        table = pa.concat_tables(batches.pop(s)) if batches[s] else QA_ARROW_SCHEMA.empty_table()
        out[s] = SplitRows(sort_by_question_id(table), by_q, eps, totals[s])
    return out


__all__ = ["CHUNK", "GenParams", "HELD_OUT", "RoomOf", "SplitRows", "SplitScan", "fit_and_pools", "fit_task",
           "generate_chunk", "generate_rows", "scan_splits", "scan_task"]
