"""Episode loading and question generation for ``qagen build``, in worker processes.

Each worker owns a fixed slice of every split (contiguous in episode_id order) and does all
the per-episode work for it: it decodes its own rows of ``<replay>/episodes/<split>.parquet``,
groups only its episodes' visibility rows, derives their facts, and later generates their
questions. The parent never holds an episode: it gets back a small :class:`Digest` per
usable episode (what priors and sentence pools read), computes those, sends them to the
workers, and gets back one Arrow record batch per split (a few buffers to pickle instead of
millions of strings). Every episode has its own generator (seeded from the run seed and its
id) and rows are put in question_id order at the end, so the number of workers cannot change
a single byte.
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
from dataclasses import dataclass, field
from operator import attrgetter
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from tqdm.auto import tqdm

from .episode import Episode, EpisodeError
from .generate import episode_rng, generate_qas
from .ingest import IngestRow, episodes_path, read_episodes
from .questions import QA, EpisodeFacts, Step, episode_facts
from .schema import CATEGORY, QA_ARROW_SCHEMA, SUMMARY_QTYPES
from .visibility import Visibility, load_visibility


class BuildError(RuntimeError):
    """A build that cannot start or finish (missing inputs, no priors, a failed worker); the
    message says what happened."""


@dataclass
class SplitEpisodes:
    split: str
    usable: list[tuple[Episode, Visibility, EpisodeFacts]] = field(default_factory=list)
    excluded: list[dict[str, str]] = field(default_factory=list)


def load_rows(split: str, rows: list[IngestRow], vis: dict[str, Visibility],
              progress: bool = False) -> SplitEpisodes:
    """Some ingested rows of a split, usable (with visibility and facts, sorted by episode id)
    or excluded with a reason naming the stage and field."""
    out = SplitEpisodes(split)
    for r in tqdm(rows, desc=f"load {split}", unit="ep", disable=not progress):
        def excl(reason: str, r=r) -> None:
            out.excluded.append({"split": split, "episode_id": r.episode_id, "task_path": r.task_path,
                                 "reason": reason})

        if r.status != "ok":
            excl(f"ingest: {r.reason}")
            continue
        v = vis.get(r.episode_id)
        if v is None:
            excl("replay: no row in the scenes table")
            continue
        if v.status != "ok":
            excl(f"replay: {v.reason}")
            continue
        try:
            ep = r.load_qa_view()
            facts = episode_facts(ep, v.known_types)
        except EpisodeError as e:
            excl(f"generate: {e.reason}")
            continue
        except (KeyError, TypeError, ValueError) as e:
            excl(f"generate: unreadable episode record ({type(e).__name__}: {e})")
            continue
        out.usable.append((ep, v, facts))
    out.usable.sort(key=lambda x: x[0].episode_id)
    out.excluded.sort(key=lambda x: (x["task_path"], x["episode_id"]))
    return out


@dataclass(frozen=True)
class Digest:
    """What priors and sentence pools read of one usable episode (the fields of
    :class:`EpisodeFacts` they use), small enough to send back to the parent."""

    episode_id: str
    steps: tuple[Step, ...]
    done: frozenset[str]
    aligned: dict[int, tuple[str, ...]]
    vis: Visibility | None  # train episodes only


@dataclass
class GenParams:
    """What generation reads besides the episodes: per split its pool and held-out
    episode/task ids; the priors, seed and cap are shared."""

    pools: dict[str, Any]
    holdout: dict[str, set[str]]
    priors: Any
    seed: int
    max_per_type: int


_EPISODE_COLS = ("split", "episode_id", "task_path", "scene", "task_type")
_episode_values = attrgetter(*_EPISODE_COLS)


def _batch(split: str, usable: list, g: GenParams) -> pa.RecordBatch:
    """The rows of some episodes of a split (sorted by id), sorted by question_id within each
    episode: the batch is in question_id order but for odd ids, which the parent checks.

    A row's question columns are its :class:`QA` (a tuple in column order); the episode's
    columns are one value per episode, repeated in Arrow."""
    hold, pool = g.holdout.get(split, set()), g.pools[split]
    episodes: list[tuple] = []
    counts: list[int] = []
    qids: list[str] = []
    qas_all: list[QA] = []
    for ep, vis, facts in usable:
        eid = ep.episode_id
        qas = generate_qas(ep, vis, episode_rng(g.seed, eid), g.max_per_type, priors=g.priors, pool=pool,
                           facts=facts)
        if eid in hold or ep.task_path in hold:
            qas = [(k, q) for k, q in qas if q.qtype not in SUMMARY_QTYPES]
        rows = sorted((f"{eid}/{q.qtype}/{k:02d}", q) for k, q in qas)
        episodes.append(_episode_values(ep))
        counts.append(len(rows))
        qids += [qid for qid, _ in rows]
        qas_all += [q for _, q in rows]
    which = pa.array(np.repeat(np.arange(len(episodes), dtype=np.int64), counts))
    ep_cols = list(zip(*episodes, strict=True)) if episodes else [()] * len(_EPISODE_COLS)
    qa_cols = list(zip(*qas_all, strict=True)) if qas_all else [()] * len(QA._fields)
    cols: dict[str, Any] = {c: pa.array(v, pa.string()).take(which) for c, v in zip(_EPISODE_COLS, ep_cols,
                                                                                   strict=True)}
    cols.update(zip(QA._fields, qa_cols, strict=True))
    cols["question_id"] = qids
    cols["category"] = [CATEGORY[q] for q in cols["qtype"]]
    return pa.RecordBatch.from_arrays([c if isinstance(c := cols[f.name], pa.Array) else pa.array(c, f.type)
                                       for f in QA_ARROW_SCHEMA], schema=QA_ARROW_SCHEMA)


class Slice:
    """One worker's episodes: ``positions[split]`` are row numbers of the split's episodes table."""

    def __init__(self, replay: Path, positions: dict[str, list[int]]):
        self.replay, self.positions = replay, positions
        self.usable: dict[str, list] = {}

    def load(self) -> dict[str, tuple[list[Digest], list[dict[str, str]]]]:
        out = {}
        for split, pos in self.positions.items():
            rows = read_episodes(self.replay, split, pos, qa_view=True)
            vis = load_visibility(self.replay, split, [r.episode_id for r in rows])
            se = load_rows(split, rows, vis)
            self.usable[split] = se.usable
            train = split == "train"  # only train's visibility feeds the priors: send no more
            out[split] = ([Digest(f.episode_id, f.steps, f.done, f.aligned, v if train else None)
                           for _, v, f in se.usable], se.excluded)
        return out

    def generate(self, g: GenParams) -> dict[str, pa.RecordBatch]:
        return {split: _batch(split, self.usable.pop(split), g) for split in self.positions}


def _serve(conn, replay: Path, splits: list[str], worker: int, workers: int) -> None:
    """A worker: find and load its slice, answer with digests, wait for GenParams, answer with
    batches."""
    # The workers are the parallelism: Arrow's own thread pool, re-created after the fork,
    # only adds threads contending for the same cores (and a second of system time each).
    pa.set_cpu_count(1)
    pa.set_io_thread_count(1)
    try:  # mimalloc (the default) pays twice jemalloc's page-fault time in a forked child
        pa.set_memory_pool(pa.jemalloc_memory_pool())
    except NotImplementedError:
        pass
    try:
        sl = Slice(replay, slice_positions(replay, splits, workers)[worker])
        conn.send(("ok", sl.load()))
        blob = conn.recv_bytes()
        if blob:
            conn.send(("ok", sl.generate(pickle.loads(blob))))
    except Exception as e:  # the parent re-raises it; a worker never dies silently
        conn.send(("error", f"{type(e).__name__}: {e}"))
    finally:
        conn.close()


def slice_positions(replay: Path, splits: list[str], workers: int) -> list[dict[str, list[int]]]:
    """Each worker's row numbers per split: contiguous runs of the episode_id order of nearly
    equal length, so the workers' batches concatenate in episode order."""
    out: list[dict[str, list[int]]] = [{} for _ in range(workers)]
    for s in splits:
        ids = pq.read_table(episodes_path(replay, s), columns=["episode_id"]).column("episode_id")
        order = pc.sort_indices(ids).to_pylist()
        for w in range(workers):
            out[w][s] = order[len(order) * w // workers: len(order) * (w + 1) // workers]
    return out


class Workers:
    """The build's worker processes (forked: they start with the parent's modules loaded), or
    one in-process :class:`Slice` for ``workers=1``. Use as a context manager."""

    def __init__(self, replay: Path, splits: list[str], workers: int, progress: bool = False):
        self.splits, self.progress = splits, progress
        self.local = Slice(replay, slice_positions(replay, splits, 1)[0]) if workers == 1 else None
        self.procs: list = []
        self.conns: list = []
        if self.local is None:
            # Each worker finds its own slice: the parent forks before it has run any Arrow
            # code, so no worker inherits the state of Arrow's thread pools.
            ctx = mp.get_context("fork")
            for w in range(workers):
                parent, child = ctx.Pipe()
                p = ctx.Process(target=_serve, args=(child, replay, splits, w, workers), daemon=True)
                p.start()
                child.close()
                self.procs.append(p)
                self.conns.append(parent)

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, *exc) -> None:
        for c in self.conns:
            if exc[0] is not None:
                try:
                    c.send_bytes(b"")  # a worker still waiting for GenParams exits
                except OSError:
                    pass
            c.close()
        for p in self.procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()

    def _gather(self, desc: str) -> list:
        got = []
        for c in tqdm(self.conns, desc=desc, unit="worker", disable=not self.progress):
            try:
                status, value = c.recv()
            except EOFError:
                raise BuildError("a build worker exited without an answer") from None
            if status != "ok":
                raise BuildError(f"build worker failed: {value}")
            got.append(value)
        return got

    def load(self) -> dict[str, tuple[list[Digest], list[dict[str, str]]]]:
        """Per split: the digests of its usable episodes (by id) and its excluded rows."""
        parts = [self.local.load()] if self.local else self._gather("load")
        out = {}
        for s in self.splits:
            digests = [d for p in parts for d in p[s][0]]
            excluded = sorted((x for p in parts for x in p[s][1]),
                              key=lambda x: (x["task_path"], x["episode_id"]))
            out[s] = (digests, excluded)
        return out

    def generate(self, g: GenParams) -> dict[str, pa.Table]:
        """Every split's questions as one table (single chunk per column) in question_id order."""
        if self.local:
            parts = [self.local.generate(g)]
        else:
            blob = pickle.dumps(g, protocol=pickle.HIGHEST_PROTOCOL)  # once, not once per worker
            for c in self.conns:
                c.send_bytes(blob)
            parts = self._gather("generate")
        return {s: sort_by_question_id(pa.Table.from_batches([p[s] for p in parts], schema=QA_ARROW_SCHEMA))
                for s in self.splits}


def sort_by_question_id(t: pa.Table) -> pa.Table:
    """``t`` in question_id order, as one chunk per column: the single-process build wrote
    single-chunk tables, and the Parquet writer's pages may break at chunk boundaries."""
    t = t.combine_chunks()
    qid = t.column("question_id")
    if t.num_rows > 1 and pc.any(pc.less(qid.slice(1), qid.slice(0, t.num_rows - 1))).as_py():
        # Arrow sorts strings by UTF-8 bytes, the same order as Python's str sort.
        t = t.take(pc.sort_indices(t, [("question_id", "ascending")]))
    return t


__all__ = ["BuildError", "Digest", "GenParams", "SplitEpisodes", "Slice", "Workers", "load_rows",
           "slice_positions", "sort_by_question_id"]
