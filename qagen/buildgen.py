"""Episode loading and question generation for ``qagen build``, in worker processes.

Each worker owns a fixed slice of every split (contiguous in episode_id order) and does all
the per-episode work for it: it decodes its own rows of ``<replay>/episodes/<split>.parquet``
(the ``qa_view`` column), groups only its episodes' visibility rows, derives their facts,
and later generates their questions. The parent never holds an episode. The exchange:

1. worker → parent: per split, a :class:`Loaded` (what the priors read of each train
   episode, the excluded episodes); then its sentence-pool part, as pickled bytes.
2. parent → workers: every worker's pool part (a parent thread forwards them while the main
   thread fits the priors); the workers build the pools and their episodes' generators.
3. parent → workers: :class:`GenParams` (priors, held-out ids, seed, cap); the workers
   generate every split and answer with a :class:`Report` per split (worker 0 also with the
   ood split it wrote meanwhile).
4. parent → workers: which shards each writes and which pieces of its rows it gives to the
   shard's writer (Arrow IPC files in a scratch folder); then, once all have given, "go";
   the workers answer with their shards' manifest entries.

Every episode has its own generator (seeded from the run seed and its id) and each row group
is written from one chunk in question_id order, so the number of workers cannot change a
single byte.
"""
from __future__ import annotations

import importlib.abc
import mmap
import multiprocessing as mp
import multiprocessing.connection as mp_connection
import os
import pickle
import shutil
import sys
import tempfile
import threading
from collections import Counter, defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field
from operator import attrgetter
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from tqdm.auto import tqdm

from .episode import Episode, EpisodeError
from .fileio import read_parquet
from .generate import episode_rng, generate_qas
from .ingest import IngestRow, episodes_path, read_episodes
from .ood import ood_table
from .priors import TrainEpisode
from .questions import QA, EpisodeFacts, SentencePool, episode_facts
from .schema import (
    CATEGORY,
    EITHER_OR_QTYPES,
    OOD_QTYPES,
    OOD_SPLIT,
    QA_ARROW_SCHEMA,
    QUESTION_QTYPES,
    SUMMARY_QTYPES,
    YES_NO_QTYPES,
)
from .shards import remove_shards, shard_owner, shard_plan, write_shard, write_shards
from .visibility import Visibility, load_visibility, read_states, visible_types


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


@dataclass
class Loaded:
    """What the parent gets back of a split's episodes (never the episodes themselves): what
    the priors read of each usable train episode, and the excluded episodes with their
    reasons. The split's sentence-pool parts go from worker to worker through the parent as
    pickled bytes: only the workers build and read the pools."""

    train: list[TrainEpisode] = field(default_factory=list)
    excluded: list[dict[str, str]] = field(default_factory=list)
    usable: int = 0


@dataclass
class GenParams:
    """What generation reads besides the episodes and the pools: per split its held-out
    episode/task ids; the priors, seed and cap are shared."""

    holdout: dict[str, set[str]]
    priors: Any
    seed: int
    max_per_type: int


_EPISODE_COLS = ("split", "episode_id", "task_path", "scene", "task_type")
_episode_values = attrgetter(*_EPISODE_COLS)


def _batch(split: str, usable: list, g: GenParams, pool: SentencePool,
           rngs: list[np.random.Generator] | None = None) -> tuple[pa.RecordBatch, dict]:
    """The rows of some episodes of a split (sorted by id), sorted by question_id within each
    episode: the batch is in question_id order but for odd ids, which the parent checks.

    A row's question columns are its :class:`QA` (a tuple in column order); the episode's
    columns are one value per episode, repeated in Arrow. ``rngs``: each episode's fresh
    :func:`episode_rng` (made here when not given). Returns the batch and its summary."""
    hold = g.holdout.get(split, set())
    if rngs is None:
        rngs = [episode_rng(g.seed, ep.episode_id) for ep, _, _ in usable]
    episodes: list[tuple] = []
    counts: list[int] = []
    ks: list[int] = []
    qas_all: list[QA] = []
    for (ep, vis, facts), rng in zip(usable, rngs, strict=True):
        eid = ep.episode_id
        qas = generate_qas(ep, vis, rng, g.max_per_type, priors=g.priors, pool=pool, facts=facts)
        if eid in hold or ep.task_path in hold:
            qas = [(k, q) for k, q in qas if q.qtype not in SUMMARY_QTYPES]
        # question_id order within the episode: qtype, then k as written ("…/100" < "…/11");
        # generate_qas gives each qtype's k ascending, which is that order below 100.
        by: defaultdict[str, list] = defaultdict(list)
        for kq in qas:
            by[kq[1].qtype].append(kq)
        if g.max_per_type > 100:
            for group in by.values():
                group.sort(key=lambda kq: f"{kq[0]:02d}")
        rows = [kq for q in sorted(by) for kq in by[q]]
        episodes.append(_episode_values(ep))
        counts.append(len(rows))
        ks += [k for k, _ in rows]
        qas_all += [q for _, q in rows]
    which = pa.array(np.repeat(np.arange(len(episodes), dtype=np.int64), counts))
    ep_cols = list(zip(*episodes, strict=True)) if episodes else [()] * len(_EPISODE_COLS)
    qa_cols = list(zip(*qas_all, strict=True)) if qas_all else [()] * len(QA._fields)
    cols: dict[str, Any] = {c: pa.array(v, pa.string()).take(which) for c, v in zip(_EPISODE_COLS, ep_cols,
                                                                                   strict=True)}
    cols.update(zip(QA._fields, qa_cols, strict=True))
    cols["category"] = [CATEGORY[q] for q in cols["qtype"]]
    cols["qtype"] = pa.array(cols["qtype"], pa.string())
    # f"{episode_id}/{qtype}/{k:02d}", joined in Arrow rather than as a Python string a row
    k2 = pc.utf8_lpad(pc.cast(pa.array(ks, pa.int64()), pa.string()), width=2, padding="0")
    cols["question_id"] = pc.binary_join_element_wise(cols["episode_id"], cols["qtype"], k2, "/")
    batch = pa.RecordBatch.from_arrays([c if isinstance(c := cols[f.name], pa.Array) else pa.array(c, f.type)
                                        for f in QA_ARROW_SCHEMA], schema=QA_ARROW_SCHEMA)
    return batch, summarize(qas_all, sum(1 for n in counts if n), QUESTION_QTYPES + SUMMARY_QTYPES)


def summarize(qas: Iterable[QA], episodes: int, qtypes: Iterable[str]) -> dict[str, Any]:
    """:func:`split_summary` of some rows, from their :class:`QA` (``episodes``: how many
    episodes they come from), without building a table."""
    by = Counter((q.qtype, q.answer, bool(q.choices) and q.choices[0] == q.answer) for q in qas)
    return _summary(((q, a, f, n) for (q, a, f), n in by.items()), sum(by.values()), episodes, qtypes)


def _summary(groups, rows: int, episodes: int, qtypes: Iterable[str]) -> dict[str, Any]:
    """The summary of (qtype, answer, first option is the answer, count) groups."""
    counts = {q: 0 for q in qtypes}
    balance: dict[str, dict[str, int]] = {}
    for q, a, first, n in sorted(groups, key=lambda g: (g[0], g[1], g[2])):
        counts[q] = counts.get(q, 0) + n
        if q in YES_NO_QTYPES or q in OOD_QTYPES:
            b = balance.setdefault(q, {"yes": 0, "no": 0})
            b[a] = b.get(a, 0) + n
        elif q in EITHER_OR_QTYPES:
            b = balance.setdefault(q, {"first": 0, "second": 0})
            b["first" if first else "second"] += n
    return {"episodes": episodes, "rows": rows, "counts": counts, "balance": dict(sorted(balance.items()))}


class Slice:
    """One worker's episodes: ``positions[split]`` are row numbers of the split's episodes table."""

    def __init__(self, replay: Path, positions: dict[str, list[int]]):
        self.replay, self.positions = replay, positions
        self.usable: dict[str, list] = {}
        self.pools: dict[str, SentencePool] = {}
        self.rngs: dict[str, list[np.random.Generator]] = {}
        self.batches: dict[str, pa.RecordBatch] = {}

    def load(self) -> dict[str, Loaded]:
        """Per split: what the parent gets back (the episodes stay here)."""
        out = {}
        for split, pos in self.positions.items():
            rows = read_episodes(self.replay, split, pos, qa_view=True)
            states = read_states(self.replay, split)
            vis = load_visibility(self.replay, split, [r.episode_id for r in rows], states)
            se = load_rows(split, rows, vis)
            self.usable[split] = se.usable
            train: list[TrainEpisode] = []
            if split == "train":  # only train's episodes feed the priors: send no more
                every = visible_types(states)  # ⊇ the universe, known before the priors
                train = [TrainEpisode.of(f, v, every) for _, v, f in se.usable]
            out[split] = Loaded(train, se.excluded, len(se.usable))
        return out

    def pool_part(self) -> dict[str, Any]:
        """Per split: this slice's sentence-pool part."""
        return {s: SentencePool.part(f for _, _, f in self.usable[s]) for s in self.positions}

    def build_pools(self, parts: list[dict[str, Any]]) -> None:
        """The split pools from every slice's part, in slice order."""
        self.pools = {s: SentencePool.from_parts(p[s] for p in parts) for s in self.positions}

    def prepare(self, seed: int) -> None:
        """What generation needs that the priors do not change: each episode's generator, and
        the sentences that name exactly one step (done while the parent fits the priors)."""
        for split, usable in self.usable.items():
            self.rngs[split] = [episode_rng(seed, ep.episode_id) for ep, _, _ in usable]
            for _, _, f in usable:
                f.named_steps  # noqa: B018 (a cached property)

    def generate(self, split: str, g: GenParams) -> Report:
        """Generate the split's rows (kept here until they are written) and report on them."""
        b, summary = _batch(split, self.usable.pop(split), g, self.pools[split], self.rngs.pop(split, None))
        self.batches[split] = b
        qid = b.column("question_id")
        ordered = b.num_rows < 2 or not pc.any(pc.less(qid.slice(1), qid.slice(0, b.num_rows - 1))).as_py()
        ends = (qid[0].as_py(), qid[b.num_rows - 1].as_py()) if b.num_rows else ("", "")
        return Report(b.num_rows, ordered, *ends, summary)

    def give(self, tasks: dict[str, Any]) -> None:
        """Write the pieces of rows other processes need, as batch files."""
        for split, t in tasks.items():
            for path, lo, hi in t["give"]:
                _write_batch(path, self.batches[split].slice(lo, hi - lo))

    def write(self, tasks: dict[str, Any], out: Path) -> dict[str, list[dict[str, Any]]]:
        """Write the shards this slice owns (its rows, and the pieces others gave as files)."""
        infos = {}
        for split, t in tasks.items():
            b = self.batches.pop(split)
            infos[split] = [write_shard(out, split, j, _rows(b, pieces)) for j, pieces in t["write"]]
        return infos


@dataclass(frozen=True)
class Report:
    """A worker's word on one split's rows, once generated: how many, whether they are in
    question_id order and its first and last id (so the parent can tell if the workers' rows
    follow one another), and their summary."""

    rows: int
    ordered: bool
    first: str
    last: str
    summary: dict[str, Any]


def _write_batch(path: str | Path, batch: pa.RecordBatch) -> None:
    """Rows as an Arrow IPC file (mapped, not unpickled, by whoever reads them)."""
    with pa.OSFile(str(path), "wb") as sink, pa.ipc.new_file(sink, batch.schema) as w:
        w.write_batch(batch)


def _read_batch(path: str | Path) -> pa.Table:
    """A batch file, mapped with every page populated at once (no page fault per 4 KiB when it
    is read); its arrays point into the mapping."""
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        m = mmap.mmap(f.fileno(), size, flags=mmap.MAP_SHARED | getattr(mmap, "MAP_POPULATE", 0),
                      prot=mmap.PROT_READ)
    return pa.ipc.open_file(pa.py_buffer(m)).read_all()


def _rows(batch: pa.RecordBatch, pieces: list[tuple[str | None, int, int]]) -> pa.Table:
    """A shard's rows from its pieces in order: (None, lo, hi) is a slice of ``batch``, (path, …)
    a batch file another worker wrote."""
    parts = [pa.Table.from_batches([batch.slice(lo, hi - lo)]) if path is None else _read_batch(path)
             for path, lo, hi in pieces]
    return pa.concat_tables(parts) if parts else QA_ARROW_SCHEMA.empty_table()


class _NoPandas(importlib.abc.MetaPathFinder):
    """pyarrow imports pandas (when installed) on its first ``pa.array`` in a process: 0.2 s of
    every build worker's time. A worker never needs pandas (and exits when the build is
    done), so in a worker the import fails and pyarrow goes on without it."""

    def find_spec(self, name, path=None, target=None):
        if name == "pandas" or name.startswith("pandas."):
            raise ImportError("qagen build workers do not import pandas")
        return None


def _write_ood(out: Path) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The ood split's shard and summary (written by worker 0 while the parent fits the priors:
    a worker never imports pandas, which pyarrow would on the parent's first ``pa.array``)."""
    table = ood_table()
    return write_shards(out, OOD_SPLIT, table), split_summary(table, OOD_QTYPES)


def _serve(conn, replay: Path, splits: list[str], worker: int, workers: int, seed: int,
           ood_out: Path | None) -> None:
    """A worker. Load its slice and answer with what the priors need, then with its pool part;
    build the pools from every worker's part and prepare while the parent fits the priors;
    wait for GenParams; generate every split and report; give the pieces of rows other
    workers' shards need; when all have given, write its own shards and answer with them."""
    # The workers are the parallelism: Arrow's own thread pool, re-created after the fork,
    # only adds threads contending for the same cores (and a second of system time each).
    pa.set_cpu_count(1)
    pa.set_io_thread_count(1)
    pa.set_memory_pool(build_memory_pool())
    if "pandas" not in sys.modules:
        sys.meta_path.insert(0, _NoPandas())
    try:
        sl = Slice(replay, slice_positions(replay, splits, workers)[worker])
        conn.send(("ok", sl.load()))
        conn.send(("ok", pickle.dumps(sl.pool_part(), protocol=pickle.HIGHEST_PROTOCOL)))
        blobs = conn.recv_bytes()
        if not blobs:
            return
        sl.build_pools([pickle.loads(b) for b in pickle.loads(blobs)])
        sl.prepare(seed)
        ood = _write_ood(ood_out) if ood_out is not None and worker == 0 else None
        blob = conn.recv_bytes()
        if not blob:
            return
        g = pickle.loads(blob)
        conn.send(("ok", ({split: sl.generate(split, g) for split in splits}, ood)))
        blob = conn.recv_bytes()  # what to give and write
        if not blob:
            return
        tasks, out = pickle.loads(blob)
        sl.give(tasks)
        conn.send(("ok", None))
        if conn.recv_bytes() != b"go":  # every worker has given its pieces
            return
        conn.send(("ok", sl.write(tasks, out)))
    except Exception as e:  # the parent re-raises it; a worker never dies silently
        conn.send(("error", f"{type(e).__name__}: {e}"))
    finally:
        conn.close()


def build_memory_pool() -> pa.MemoryPool:
    """The Arrow memory pool a build runs on: the system allocator. A build allocates each
    big buffer once; mimalloc (Arrow's default) touches fresh memory several times slower
    (combining the train table's chunks takes 0.6 s on it, 0.1 s on malloc)."""
    return pa.system_memory_pool()


def slice_positions(replay: Path, splits: list[str], workers: int) -> list[dict[str, list[int]]]:
    """Each worker's row numbers per split: contiguous runs of the episode_id order of nearly
    equal length, so the workers' batches concatenate in episode order."""
    out: list[dict[str, list[int]]] = [{} for _ in range(workers)]
    for s in splits:
        ids = read_parquet(episodes_path(replay, s), columns=["episode_id"]).column("episode_id")
        order = pc.sort_indices(ids).to_pylist()
        for w in range(workers):
            out[w][s] = order[len(order) * w // workers: len(order) * (w + 1) // workers]
    return out


class Workers:
    """The build's worker processes (forked: they start with the parent's modules loaded), or
    one in-process :class:`Slice` for ``workers=1``. Use as a context manager: leaving it
    stops the workers and removes their scratch folder (a temporary directory).

    Call :meth:`load`, :meth:`start` and :meth:`write`, once each, in that order."""

    def __init__(self, replay: Path, splits: list[str], workers: int, progress: bool = False, seed: int = 0,
                 ood_out: Path | None = None):
        self.splits, self.progress, self.seed, self.ood_out = splits, progress, seed, ood_out
        self._ood: tuple[list[dict[str, Any]], dict[str, Any]] | None = None
        self.local = Slice(replay, slice_positions(replay, splits, 1)[0]) if workers == 1 else None
        self.procs: list = []
        self.conns: list = []
        self.scratch: Path | None = None
        self._forward: threading.Thread | None = None
        self._forward_error: BaseException | None = None
        if self.local is None:
            self.scratch = Path(tempfile.mkdtemp(prefix="qagen-build-"))
            # Each worker finds its own slice: the parent forks before it has run any Arrow
            # code, so no worker inherits the state of Arrow's thread pools.
            ctx = mp.get_context("fork")
            for w in range(workers):
                parent, child = ctx.Pipe()
                p = ctx.Process(target=_serve, args=(child, replay, splits, w, workers, seed, ood_out),
                                daemon=True)
                p.start()
                child.close()
                self.procs.append(p)
                self.conns.append(parent)

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, *exc) -> None:
        if self._forward is not None:
            self._forward.join()
        for c in self.conns:
            if exc[0] is not None:
                try:
                    c.send_bytes(b"")  # a worker still waiting for its pools or GenParams exits
                except OSError:
                    pass
            c.close()
        for p in self.procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
        if self.scratch is not None:
            shutil.rmtree(self.scratch, ignore_errors=True)

    def _gather(self, desc: str) -> list:
        """One answer per worker, in worker order, taken as each arrives (a worker that
        finishes first is unpickled while the others still work)."""
        got: dict[int, Any] = {}
        pending = dict(enumerate(self.conns))
        with tqdm(total=len(pending), desc=desc, unit="worker", disable=not self.progress) as bar:
            while pending:
                for c in mp_connection.wait(list(pending.values())):
                    w = next(i for i, pc_ in pending.items() if pc_ is c)
                    del pending[w]
                    try:
                        status, value = c.recv()
                    except EOFError:
                        raise BuildError("a build worker exited without an answer") from None
                    if status != "ok":
                        raise BuildError(f"build worker failed: {value}")
                    got[w] = value
                    bar.update()
        return [got[w] for w in range(len(self.conns))]

    def _forward_pools(self) -> None:
        """Every worker's pool part to every worker (in a thread: the parent fits the priors
        meanwhile)."""
        try:
            blobs = pickle.dumps(self._gather("pools"), protocol=pickle.HIGHEST_PROTOCOL)
            for c in self.conns:
                c.send_bytes(blobs)
        except BaseException as e:  # re-raised by generate()
            self._forward_error = e

    def load(self) -> dict[str, Loaded]:
        """Per split, the workers' :class:`Loaded` put together (train episodes by id, excluded
        by task path). The workers go on to build their pools meanwhile."""
        if self.local:
            parts = [self.local.load()]
            self.local.build_pools([self.local.pool_part()])
            self.local.prepare(self.seed)
            self._ood = _write_ood(self.ood_out) if self.ood_out is not None else None
        else:
            parts = self._gather("load")
            self._forward = threading.Thread(target=self._forward_pools, name="qagen-pools", daemon=True)
            self._forward.start()
        out = {}
        for s in self.splits:
            out[s] = Loaded([e for p in parts for e in p[s].train],
                            sorted((x for p in parts for x in p[s].excluded),
                                   key=lambda x: (x["task_path"], x["episode_id"])),
                            sum(p[s].usable for p in parts))
        return out

    def start(self, g: GenParams) -> None:
        """Send the workers what generation reads; they start at once."""
        if g.seed != self.seed:
            raise ValueError(f"GenParams.seed {g.seed} differs from the workers' seed {self.seed}")
        self._params = g
        if self.local:
            return
        if self._forward is not None:
            self._forward.join()
            self._forward = None
            if self._forward_error is not None:
                raise self._forward_error
        blob = pickle.dumps(g, protocol=pickle.HIGHEST_PROTOCOL)  # once, not once per worker
        for c in self.conns:
            try:
                c.send_bytes(blob)
            except OSError:  # the worker has stopped: its last message says why
                self._raise_stopped(c)

    @staticmethod
    def _raise_stopped(c) -> None:
        try:
            while c.poll(5):
                status, value = c.recv()
                if status != "ok":
                    raise BuildError(f"build worker failed: {value}")
        except (EOFError, OSError):
            pass
        raise BuildError("a build worker exited without an answer")

    def write(self, out: Path) -> dict[str, tuple[list[dict[str, Any]], dict[str, Any]]]:
        """Per split, its shards' manifest entries and its summary. Each shard is written by
        the worker that holds most of its rows (in parallel; the others give it theirs as
        files); a split whose rows are not in question_id order across workers (ids where
        one is another's prefix) is gathered here and sorted instead."""
        g = self._params
        n = len(self.conns) or 1
        if self.local:
            reports = [{s: self.local.generate(s, g) for s in self.splits}]
        else:
            answers = self._gather("generate")
            reports, self._ood = [r for r, _ in answers], answers[0][1]
        tasks: list[dict[str, Any]] = [{} for _ in range(n)]
        gathered = []
        for s in self.splits:
            rs = [r[s] for r in reports]
            filled = [r for r in rs if r.rows]
            follow = all(a.last < b.first for a, b in zip(filled, filled[1:], strict=False))
            if all(r.ordered for r in rs) and follow:
                for w in range(n):
                    tasks[w][s] = {"give": [], "write": []}
                for j, pieces in enumerate(shard_plan([r.rows for r in rs])):
                    owner = shard_owner(pieces)
                    mine = []
                    for w, lo, hi in pieces:
                        path = None if w == owner else str(self._scratch_path(f"{s}-{j:05d}-w{w:03d}"))
                        if path is not None:
                            tasks[w][s]["give"].append((path, lo, hi))
                        mine.append((path, lo, hi))
                    tasks[owner][s]["write"].append((j, mine))
            else:
                gathered.append(s)
                for w, r in enumerate(rs):
                    path = str(self._scratch_path(f"{s}-all-w{w:03d}"))
                    tasks[w][s] = {"give": [(path, 0, r.rows)], "write": []}
            remove_shards(out, s)
        if self.local:
            self.local.give(tasks[0])
            written = [self.local.write(tasks[0], out)]
        else:
            blobs = [pickle.dumps((t, out), protocol=pickle.HIGHEST_PROTOCOL) for t in tasks]
            for c, b in zip(self.conns, blobs, strict=True):
                c.send_bytes(b)
            self._gather("give")
            for c in self.conns:
                c.send_bytes(b"go")
            written = self._gather("write")
        result = {}
        for s in self.splits:
            summary = merge_summaries([r[s].summary for r in reports])
            if s in gathered:
                table = pa.concat_tables([_read_batch(p) for t in tasks for p, _, _ in t[s]["give"]])
                shards = write_shards(out, s, sort_by_question_id(table))
            else:
                shards = sorted((x for w in written for x in w.get(s, [])), key=lambda x: x["path"])
            result[s] = (shards, summary)
        if self._ood is not None:
            result[OOD_SPLIT] = self._ood
        return result

    def _scratch_path(self, name: str) -> Path:
        if self.scratch is None:  # in-process: a scratch folder only when a split is gathered
            self.scratch = Path(tempfile.mkdtemp(prefix="qagen-build-"))
        return self.scratch / f"{name}.arrow"


def split_summary(table: pa.Table, qtypes: Iterable[str]) -> dict[str, Any]:
    """Counts, yes/no balance and either/or option position of one split's rows (grouped in
    Arrow)."""
    groups = []
    if table.num_rows:
        ch = table.column("choices")
        empty = pa.scalar([""], pa.list_(pa.string()))
        c0 = pc.list_element(pc.if_else(pc.greater(pc.list_value_length(ch), 0), ch, empty), 0)
        first = pc.fill_null(pc.equal(c0, table.column("answer")), False)
        t = pa.table({"qtype": table.column("qtype"), "answer": table.column("answer"), "first": first})
        by = t.group_by(["qtype", "answer", "first"]).aggregate([([], "count_all")]).to_pylist()
        groups = [(r["qtype"], r["answer"], r["first"], r["count_all"]) for r in by]
    ep = table.column("episode_id")
    eps = pc.count_distinct(pc.filter(ep, pc.not_equal(ep, ""))).as_py()
    return _summary(groups, table.num_rows, eps, qtypes)


def merge_summaries(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """The :func:`split_summary` of disjoint sets of episodes' rows put together: the summary of
    all their rows."""
    out: dict[str, Any] = {"episodes": 0, "rows": 0, "counts": {}, "balance": {}}
    for p in parts:
        out["episodes"] += p["episodes"]
        out["rows"] += p["rows"]
        for q, n in p["counts"].items():
            out["counts"][q] = out["counts"].get(q, 0) + n
        for q, b in p["balance"].items():
            mb = out["balance"].setdefault(q, {})
            for k, n in b.items():
                mb[k] = mb.get(k, 0) + n
    out["balance"] = dict(sorted(out["balance"].items()))
    return out


def sort_by_question_id(t: pa.Table) -> pa.Table:
    """``t`` in question_id order (its chunks as they are unless it had to be sorted)."""
    qid = t.column("question_id")
    if t.num_rows > 1 and pc.any(pc.less(qid.slice(1), qid.slice(0, t.num_rows - 1))).as_py():
        # Arrow sorts strings by UTF-8 bytes, the same order as Python's str sort.
        t = t.take(pc.sort_indices(t, [("question_id", "ascending")]))
    return t


__all__ = ["BuildError", "GenParams", "Loaded", "Report", "SplitEpisodes", "Slice", "Workers",
           "load_rows", "merge_summaries", "slice_positions", "sort_by_question_id",
           "split_summary", "summarize", "write_shards"]
