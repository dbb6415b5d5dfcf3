"""The extended config's draw on the shared executor, a chunk of episodes at a time.

:func:`draw_task` loads a chunk's episodes (``SplitTables.chunk``) and draws every type's sure
candidates of each usable one, each question with its evidence states: the candidates as an Arrow
table of question columns, their units as :class:`Sketches` (per unit its key, answer class and
number of questions: what :func:`~.base.select` reads), why an episode offered nothing, and the
episodes config rows of the chunk's usable episodes. The parent balances each (split, type) over
the split's sketches as soon as the split's chunks are in and takes the kept rows out of the
candidates (:func:`kept_rows`): nothing is drawn twice, and no process holds a split as Python
objects.

Every type is drawn on its own: each episode's generator for it is the type's child of the
episode's seeded generator, and the split is balanced per type with its own seeded generator, so a
type's rows do not depend on which process drew them, on the chunking or on the other types
(tested).
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import pyarrow as pa

from qagen.corpus.episode_rows import episode_rows
from qagen.corpus.generate import episode_rng
from qagen.corpus.questions import Context, NoQuestion
from qagen.corpus.questions.base import EvidenceContext
from qagen.corpus.rows import EPISODE_COLUMNS, episode_values, qa_columns, with_episodes
from qagen.plumbing.ipc import pack, unpack

from . import CONFIG, TYPES
from .base import Unit, balance
from .detail import details_of

_EPISODE_ID = EPISODE_COLUMNS.index("episode_id")
_work: dict[str, Any] = {}  # in a worker: the splits' tables, the priors and the seed (set by init_work)


def init_work(work: dict[str, Any]) -> None:
    global _work
    _work = work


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

    @classmethod
    def of(cls, units: list[tuple[int, Unit]]) -> Sketches:
        """The sketches of ``(episode, unit)``s, in their order."""
        out = cls()
        keys, answers = out._codes
        cols = ([e for e, _ in units], [keys.setdefault(u.key, len(keys)) for _, u in units],
                [answers.setdefault(u.answer, len(answers)) for _, u in units],
                [len(u.qas) for _, u in units])
        out.keys, out.answers = list(keys), list(answers)
        out._cols = [[np.array(c, np.int64)] for c in cols]
        return out

    def extend(self, other: Sketches, first: int) -> None:
        """``other``'s units after these, its episodes numbered from ``first``."""
        e, k, a, n = other.arrays()
        remap = [np.array([self._code(j, v) for v in vals] or [0], np.int64)
                 for j, vals in enumerate((other.keys, other.answers))]
        for col, arr in zip(self._cols, (e + first, remap[0][k], remap[1][a], n), strict=True):
            col.append(arr)

    def __len__(self) -> int:
        return sum(len(a) for a in self._cols[0])

    def arrays(self) -> tuple[np.ndarray, ...]:
        return tuple(np.concatenate(c) if c else np.zeros(0, np.int64) for c in self._cols)

    def _code(self, j: int, value: Any) -> int:
        codes = self._codes[j]
        if value not in codes:
            codes[value] = len(codes)
            (self.keys, self.answers)[j].append(value)
        return codes[value]

    def __getstate__(self):
        return {"keys": self.keys, "answers": self.answers, "cols": self._cols}

    def __setstate__(self, state) -> None:
        self.keys, self.answers, self._cols = state["keys"], state["answers"], state["cols"]
        self._codes = ({k: i for i, k in enumerate(self.keys)}, {a: i for i, a in enumerate(self.answers)})


def draw_task(item: tuple[str, int, int]) -> dict[str, Any]:
    """A chunk's draw (episodes numbered among the chunk's usable ones): ``episodes``, per usable
    episode its values of ``EPISODE_COLUMNS``; ``excluded``; per type its ``sketches``, its
    ``candidates`` (packed: ``qagen.plumbing.ipc``; the question columns, a row per question of
    every unit in the sketches' order) and ``why`` (episode, reason)
    it offered nothing; ``episode_rows`` (packed, where the build writes them)."""
    split, lo, hi = item
    chunk = _work["tables"][split].chunk(lo, hi)
    se = chunk.load()
    details = details_of(chunk.states, chunk.scenes, chunk.replay)
    priors, seed = _work["priors"], _work["seed"]
    units_of: list[list[tuple[int, Unit]]] = [[] for _ in TYPES]
    qas: list[list] = [[] for _ in TYPES]
    evidence: list[list] = [[] for _ in TYPES]
    why: list[list[tuple[int, str]]] = [[] for _ in TYPES]
    for e, u in enumerate(se.usable):
        eid = u.episode.episode_id
        rngs = episode_rng(seed, f"{CONFIG}/{eid}").spawn(len(TYPES))
        ev = EvidenceContext(u.facts, se.states[eid])
        for ti, t in enumerate(TYPES):
            ctx = Context(u.facts, u.visibility, rngs[ti], t.record.cap(0), priors.room(u.visibility.room),
                          None, {"detail": details[eid]}, qtype=t.name)
            try:
                units = t.units(ctx)
            except NoQuestion as no:
                why[ti].append((e, no.reason))
                continue
            units_of[ti] += [(e, x) for x in units]
            for x in units:
                qas[ti] += x.qas
            evidence[ti] += [t.record.evidence_states(q, ev) for q in qas[ti][len(evidence[ti]):]]
    # compressed: the parent holds a split's until it is balanced
    candidates = [pack(pa.table(qa_columns(q, v)), "lz4") for q, v in zip(qas, evidence, strict=True)]
    out = {"episodes": [episode_values(u.episode) for u in se.usable], "excluded": se.excluded,
           "sketches": [Sketches.of(u) for u in units_of], "candidates": candidates, "why": why,
           "episode_rows": None}
    if _work["episodes"]:
        out["episode_rows"] = pack(episode_rows(chunk.states, split, se.usable, chunk.frames()), "lz4")
    return out


def kept_rows(ti: int, split: str, sketches: Sketches, candidates: list[bytes], episodes: list[tuple],
              seed: int) -> tuple[pa.Table, np.ndarray]:
    """Type ``TYPES[ti]`` balanced over a split: the rows kept of its ``candidates`` (every chunk's,
    packed, in order; ``sketches`` their units, episodes numbered over the split's usable ones, whose
    values of ``EPISODE_COLUMNS`` are ``episodes``), per episode numbered in a seeded order that
    knows nothing of the answer; and the numbers of the episodes asked."""
    t = TYPES[ti]
    ue, uk, ua, un = sketches.arrays()
    rng = episode_rng(seed, f"{CONFIG}/{split}/{t.name}")
    units = np.array(balance(ue, uk, ua, un, sketches.keys, sketches.answers, t.classes,
                             t.record.spec.most or 10, rng), np.int64)
    # a unit's questions are rows start[u]:start[u] + n[u] of the candidates, kept together
    count = un[units]
    first = (np.cumsum(un) - un)[units]
    at = np.repeat(first - np.cumsum(count) + count, count) + np.arange(count.sum())
    rows = _take(candidates, at)
    e = np.repeat(ue[units], count).tolist()
    eid = [episodes[x][_EPISODE_ID] for x in e]
    # sorted by (question, answer) the number k told the answer of a type with few rows per
    # episode (object states: k of n gave 0.62 on valid_seen); the hash's ties stay in kept order
    digest = [hashlib.sha256(f"{seed}:{i}:{q}".encode()).digest()
              for i, q in zip(eid, rows.column("question").to_pylist(), strict=True)]
    order = sorted(range(len(e)), key=lambda j: (e[j], digest[j]))
    ks, last, k = [], None, 0
    for j in order:
        k = k + 1 if e[j] == last else 0
        last = e[j]
        ks.append(k)
    rows = rows.take(pa.array(order, pa.int64()))
    which = np.array([e[j] for j in order], np.int64)
    return with_episodes(episodes, which, ks, dict(zip(rows.column_names, rows.columns, strict=True))), \
        np.unique(which)


def _take(packed: list[bytes], at: np.ndarray) -> pa.Table:
    """Rows ``at`` of the packed chunks' tables put end to end, one chunk unpacked at a time (train's
    seen_by candidates whole were some 120 MiB)."""
    order = np.argsort(at, kind="stable")
    parts, start = [], 0
    for b in packed:
        t = unpack(b)
        lo, hi = np.searchsorted(at[order], [start, start + t.num_rows])
        parts.append(t.take(pa.array(at[order[lo:hi]] - start, pa.int64())))
        start += t.num_rows
    if not parts:
        return pa.table(qa_columns([], []))
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    return pa.concat_tables(parts).take(pa.array(inverse, pa.int64()))


__all__ = ["Sketches", "draw_task", "init_work", "kept_rows"]
