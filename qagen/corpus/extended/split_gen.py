"""A split of the extended config on the shared executor, a chunk of episodes at a time, in two
passes over the chunks with the balancing between them:

1. :func:`units_task`: a chunk's episodes loaded (``SplitTables.chunk``) and every type's sure
   candidates drawn, sent back as sketches (per unit its key, answer class and number of
   questions: what :func:`~.base.select` reads), with why an episode offered nothing;
2. :func:`select_task`: each type balanced over the whole split on the sketches, one task a
   (split, type), the workers forked with every chunk's sketches gathered;
3. :func:`rows_task`: the chunk's episodes loaded again, the kept units drawn again (each episode's
   generator for a type is the type's child of the episode's seeded generator, so a draw is the
   same in any process and any pass) and turned into rows, with the episodes config rows of the
   episodes asked.

A type's rows do not depend on which process drew them, on the chunking or on the other types, so
the bytes are those of the split drawn in one process (tested). No process holds a split as
Python objects: the workers fork with the split's Arrow tables and load their own chunk.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import pyarrow as pa

from qagen.corpus.episode_rows import episode_rows
from qagen.corpus.generate import episode_rng
from qagen.corpus.load import SplitEpisodes, SplitTables
from qagen.corpus.questions import Context, NoQuestion
from qagen.corpus.questions.base import EvidenceContext
from qagen.corpus.rows import row_dict
from qagen.plumbing.ipc import pack
from qagen.plumbing.schema import QA_ARROW_SCHEMA

from . import CONFIG, TYPES
from .base import Unit, select
from .detail import EpisodeDetail, details_of

_work: dict[str, Any] = {}  # in a worker: the splits' tables, the priors, the seed and what was kept


def init_work(work: dict[str, Any]) -> None:
    global _work
    _work = work


def _load(split: str, lo: int, hi: int, states: bool = True
          ) -> tuple[SplitTables, SplitEpisodes, dict[str, EpisodeDetail]]:
    chunk = _work["tables"][split].chunk(lo, hi)
    return chunk, chunk.load(states=states), details_of(chunk.states, chunk.scenes, chunk.replay)


def _units(u, detail: EpisodeDetail, ti: int) -> list[Unit]:
    """Type ``TYPES[ti]``'s sure candidates of a usable episode (raises NoQuestion)."""
    t, priors = TYPES[ti], _work["priors"]
    rng = episode_rng(_work["seed"], f"{CONFIG}/{u.episode.episode_id}").spawn(len(TYPES))[ti]
    ctx = Context(u.facts, u.visibility, rng, t.record.cap(0), priors.room(u.visibility.room), None,
                  {"detail": detail}, qtype=t.name)
    return t.units(ctx)


class Sketches:
    """The units of one type in some episodes, as :func:`~.base.select` reads them, in arrays: per
    unit its episode's number, its key and answer class (codes into ``keys`` and ``answers``) and
    its number of questions. A train split's ~10^6 units as Python objects took some 370 MiB of
    the parent."""

    def __init__(self) -> None:
        self.keys: list[Any] = []
        self.answers: list[str] = []
        self._codes: tuple[dict, dict] = ({}, {})
        self._cols: list[list[np.ndarray]] = [[], [], [], []]
        self._rows: list[tuple[int, int, int, int]] = []

    def add(self, e: int, key: Any, answer: str, n: int) -> None:
        self._rows.append((e, self._code(0, key), self._code(1, answer), n))

    def extend(self, other: Sketches, first: int) -> None:
        """``other``'s units after these, its episodes numbered from ``first``."""
        e, k, a, n = other.arrays()
        remap = [np.array([self._code(j, v) for v in vals] or [0], np.int32)
                 for j, vals in enumerate((other.keys, other.answers))]
        for col, arr in zip(self._cols, (e + first, remap[0][k], remap[1][a], n), strict=True):
            col.append(arr)

    def __len__(self) -> int:
        return len(self._rows) + sum(len(a) for a in self._cols[0])

    def arrays(self) -> tuple[np.ndarray, ...]:
        if self._rows:
            for col, arr in zip(self._cols, np.array(self._rows, np.int64).T, strict=True):
                col.append(arr)
            self._rows = []
        return tuple(np.concatenate(c) if c else np.zeros(0, np.int64) for c in self._cols)

    def units(self) -> list[tuple[int, Unit]]:
        """The units in their order, each (episode, Unit), a unit's questions standing in as (its
        index among its episode's units, k)."""
        out, index, qas = [], {}, {}
        keys, answers = self.keys, self.answers
        for e, k, a, n in zip(*(c.tolist() for c in self.arrays()), strict=True):
            i = index[e] = index.get(e, -1) + 1
            q = qas.get((i, n))
            if q is None:
                q = qas[i, n] = tuple((i, j) for j in range(n))
            out.append((e, Unit(keys[k], answers[a], q)))
        return out

    def _code(self, j: int, value: Any) -> int:
        codes = self._codes[j]
        if value not in codes:
            codes[value] = len(codes)
            (self.keys, self.answers)[j].append(value)
        return codes[value]

    def __getstate__(self):
        self.arrays()
        return {"keys": self.keys, "answers": self.answers, "cols": self._cols}

    def __setstate__(self, state) -> None:
        self.keys, self.answers, self._cols, self._rows = state["keys"], state["answers"], state["cols"], []
        self._codes = ({k: i for i, k in enumerate(self.keys)}, {a: i for i, a in enumerate(self.answers)})


def units_task(item: tuple[str, int, int]) -> tuple[int, list, list[Sketches], list]:
    """A chunk's number of usable episodes, its excluded ones and, per type, the :class:`Sketches`
    of its units and ``(episode, why it offered nothing)``, the episode numbered among the chunk's
    usable ones."""
    split, lo, hi = item
    _, se, details = _load(split, lo, hi, states=False)  # the rows' evidence is the second pass's
    sketches = [Sketches() for _ in TYPES]
    why: list[list[tuple[int, str]]] = [[] for _ in TYPES]
    for e, u in enumerate(se.usable):
        for ti in range(len(TYPES)):
            try:
                for x in _units(u, details[u.episode.episode_id], ti):
                    sketches[ti].add(e, x.key, x.answer, len(x.qas))
            except NoQuestion as no:
                why[ti].append((e, no.reason))
    return len(se.usable), se.excluded, sketches, why


def select_task(item: tuple[str, int]) -> dict[int, list[tuple[int, int]]]:
    """Type ``TYPES[ti]`` balanced over a split from its units' sketches (episodes numbered over the
    split's usable ones): per episode, the (unit, question) kept of its units, in the order
    :func:`~.base.select` kept them."""
    split, ti = item
    t = TYPES[ti]
    rng = episode_rng(_work["seed"], f"{CONFIG}/{split}/{t.name}")
    kept = select(_work["sketches"][split][ti].units(), t.classes, t.record.spec.most or 10, rng)
    out: dict[int, list[tuple[int, int]]] = {}
    for e, q in kept:
        out.setdefault(e, []).append(q)
    return out


def rows_task(item: tuple[str, int, int]) -> tuple[list[bytes], bytes | None]:
    """A chunk's rows of every type (packed: ``qagen.plumbing.ipc``), each type's sorted per episode by
    a seeded hash, and (where the build writes it) the episodes config rows of its episodes asked."""
    split, lo, hi = item
    chunk, se, details = _load(split, lo, hi)
    first = _work["first"][split, lo]  # the chunk's first usable episode's number in the split
    seed = _work["seed"]
    tables, asked = [], set()
    for ti, t in enumerate(TYPES):
        kept = _work["kept"][split][ti]
        rows = []
        for e, u in enumerate(se.usable):
            picks = kept.get(first + e)
            if not picks:
                continue
            units = _units(u, details[u.episode.episode_id], ti)
            qs = [units[i].qas[k] for i, k in picks]
            ep = u.episode
            # numbered in a seeded order that knows nothing of the answer: sorted by (question,
            # answer), k told the answer of a type with few rows per episode (object states: k of n
            # gave 0.62 on valid_seen)
            qs.sort(key=lambda q: hashlib.sha256(f"{seed}:{ep.episode_id}:{q.question}".encode()).digest())
            ev = EvidenceContext(u.facts, se.states[ep.episode_id])
            rows += [row_dict(ep, q, k, t.record.evidence_states(q, ev)) for k, q in enumerate(qs)]
            asked.add(ep.episode_id)
        tables.append(pack(pa.Table.from_pylist(rows, schema=QA_ARROW_SCHEMA)))
    ep_rows = None
    if _work["episodes"]:
        usable = [u for u in se.usable if u.episode.episode_id in asked]
        ep_rows = pack(episode_rows(chunk.states, split, usable, chunk.frames()))
    return tables, ep_rows


__all__ = ["Sketches", "init_work", "rows_task", "select_task", "units_task"]
