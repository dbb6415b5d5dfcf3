"""Ingest: an episode source's episodes → one compact Parquet table of episodes per split.

Later stages read ``<dir>/episodes/<split>.parquet`` (a few MB) instead of re-parsing the
source (ALFRED: 1.4 GB of JSON); the source is any :class:`~qagen.sources.base.EpisodeSource`.
Each row holds the trimmed, checked :class:`~qagen.sources.episode.Episode` as
JSON, or, for a trajectory that failed its checks, status ``quarantined`` and the reason.
Beside it, ``qa_view`` holds :meth:`Episode.qa_view` (no poses, no navigation): a quarter
of the bytes, and all that ``qagen build`` decodes; ``frames`` the frame of each state, where the
source has them (the builds name them from here, never reading the source again).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from itertools import islice
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from qagen.plumbing.executor import default_workers, iter_items
from qagen.plumbing.fileio import read_json, read_parquet, write_json, write_parquet
from qagen.plumbing.ipc import pack, unpack
from qagen.plumbing.nogc import without_cyclic_gc

from .base import EpisodeSource, Unreadable
from .episode import Episode
from .frames import episodes_with_frames
from .registry import open_source
from .replay_tables import episodes_path

EPISODES_SCHEMA = pa.schema(
    [
        ("episode_id", pa.string()),  # task_id, or task_path when unreadable
        ("split", pa.string()),
        ("task_path", pa.string()),
        ("scene", pa.string()),
        ("status", pa.string()),  # "ok" | "quarantined"
        ("reason", pa.string()),
        ("source", pa.string()),
        ("episode", pa.binary()),  # Episode.to_json(), null when quarantined
        ("qa_view", pa.binary()),  # Episode.qa_view().to_json(), null when quarantined
        # the source's frame of each state (ALFRED's image names; qagen.sources.frames), null where
        # it has none: the build's episodes config names them without reading the source again
        ("frames", pa.list_(pa.string())),
    ]
)
INGEST_VERSION = "3"  # 3: frames
_BATCH = 256  # rows a worker holds as Python objects at a time


@dataclass(frozen=True)
class IngestRow:
    episode_id: str
    split: str
    task_path: str
    scene: str
    status: str
    reason: str
    source: str
    episode: bytes | None  # None when quarantined, or not read (read_episodes(qa_view=True))
    qa_view: bytes | None = None  # None when quarantined, or not read (read_episodes())
    frames: tuple[str | None, ...] | None = None  # None where the source has none, or not read

    def load(self) -> Episode:
        assert self.episode is not None, "quarantined rows carry no episode"
        return Episode.from_json(self.episode)

    def load_qa_view(self) -> Episode:
        data = self.qa_view
        if data is None:  # a row made by hand: derive the view
            return self.load().qa_view()
        return Episode.from_json(data)


def _row(item: Episode | Unreadable, frames: tuple[str | None, ...] | None = None) -> IngestRow:
    if isinstance(item, Unreadable):
        return IngestRow(item.episode_id, item.split, item.task_path, "", "quarantined", item.reason,
                         item.source, None)
    ep = item
    return IngestRow(ep.episode_id, ep.split, ep.task_path, ep.scene, "ok", "", ep.source, ep.to_json(),
                     ep.qa_view().to_json(), frames)


def _ingest_part(job: tuple[str, str, int, int]) -> bytes:
    """The episodes table of one part of a split (packed, lz4: ``qagen.plumbing.ipc``): every
    ``parts``-th episode of the source, made a batch of rows at a time. Each worker reads the whole
    source (ALFRED: zstd and the tar headers, ~0.3 ms an episode) and parses only its own part
    (~0.7 ms an episode), with its frames from the same file."""
    spec, split, part, parts = job
    items = iter(episodes_with_frames(open_source(spec), split, part, parts))
    batches = [episodes_table([])]
    while got := list(islice(items, _BATCH)):
        batches.append(episodes_table([_row(e, f) for e, f in got]))
    return pack(pa.concat_tables(batches), "lz4")  # JSON: a third of the bytes to hold and send


def _ingest_splits(source: EpisodeSource, splits: list[str], progress: bool,
                   workers: int | None) -> Iterator[tuple[str, pa.Table]]:
    """Each split's episodes table, its rows sorted by task path (duplicates quarantined), as
    soon as its parts are in; all splits' parts parsed in one pool of ``workers`` (default: one
    per core). The parent holds a split as Arrow, never as Python rows: as rows, the three
    splits took the parent to ~590 MiB, and the heap they left (~540 MiB) stayed with the replay
    that ingest runs in."""
    n = workers or default_workers()
    jobs = [(source.spec, split, k, n) for split in splits for k in range(n)]
    parts = iter_items(_ingest_part, jobs, workers=n, desc=f"ingest {','.join(splits)} ({n} parts each)",
                       progress=progress, chunksize=1, unit="parts")
    got: list[pa.Table] = []
    for (_, split, k, _), packed in zip(jobs, parts, strict=True):
        got.append(unpack(packed))
        if k == n - 1:  # the split's parts joined, sorted (a stable sort) and let go
            t, got = pa.concat_tables(got), []
            t = t.take(pc.sort_indices(t, [("task_path", "ascending")]))
            yield split, _mark_duplicates(t)


def _mark_duplicates(t: pa.Table) -> pa.Table:
    """``t`` with each ok row whose episode_id an earlier ok row already has quarantined, as that
    row's duplicate: its episode, view and frames null."""
    first: dict[str, int] = {}
    why: dict[int, str] = {}
    paths = t.column("task_path").to_pylist()
    for i, (e, status) in enumerate(zip(t.column("episode_id").to_pylist(), t.column("status").to_pylist(),
                                        strict=True)):
        if status != "ok":
            continue
        if e in first:
            why[i] = f"task_id: duplicate of {paths[first[e]]}"
        else:
            first[e] = i
    t = t.combine_chunks()
    if not why:
        return t
    dup = pa.array([i in why for i in range(t.num_rows)])
    reasons = pa.array([why.get(i, r) for i, r in enumerate(t.column("reason").to_pylist())], pa.string())
    cols = {"status": pc.if_else(dup, "quarantined", t.column("status")), "reason": reasons}
    for c in ("episode", "qa_view", "frames"):
        cols[c] = pc.if_else(dup, pa.nulls(t.num_rows, t.schema.field(c).type), t.column(c))
    return pa.table({c: cols.get(c, t.column(c)) for c in t.column_names}, schema=t.schema)


def episodes_table(rows: list[IngestRow]) -> pa.Table:
    """The episodes table of some rows (``qa_view`` derived where a row lacks it)."""
    rows = [replace(r, qa_view=r.load().qa_view().to_json()) if r.qa_view is None and r.episode else r
            for r in rows]
    cols = {name: [getattr(r, name) for r in rows] for name in EPISODES_SCHEMA.names}
    return pa.table(cols, schema=EPISODES_SCHEMA)


@without_cyclic_gc
def ingest(
    source: EpisodeSource | str | Path | None,
    splits: Iterable[str],
    work_dir: str | Path,
    progress: bool = True,
    force: bool = False,
    workers: int | None = None,
) -> dict[str, Path]:
    """Write ``<work_dir>/episodes/<split>.parquet`` for each split; skip splits already ingested
    from the same input checksum. ``source``: an episode source or what names one
    (``qagen.sources.registry.open_source``: None is ALFRED at its default location)."""
    src = open_source(source)
    out: dict[str, Path] = {}
    todo: dict[str, dict] = {}
    for split in splits:
        path = out[split] = episodes_path(work_dir, split)
        stamp_path = path.with_suffix(".json")
        stamp = {"ingest_version": INGEST_VERSION, "inputs": src.checksums([split])}
        if force or not (path.exists() and stamp_path.exists() and read_json(stamp_path) == stamp):
            todo[split] = stamp
    if todo:
        for split, table in _ingest_splits(src, list(todo), progress, workers):
            # zstd level 3, not fileio's 9: for this work table (read back column by column by
            # replay and build) it writes in a fifth of the time, 15 MB instead of 11 for train
            write_parquet(out[split], table, compression_level=3)
            del table
            pa.default_memory_pool().release_unused()
            write_json(out[split].with_suffix(".json"), todo[split])
    return out


def read_episodes(work_dir: str | Path, split: str, qa_view: bool = False) -> list[IngestRow]:
    """The split's rows with one of the two episode records read, the other left None: the full
    ``episode`` (what replay needs), or with ``qa_view`` that view (what question generation needs);
    their frames are not read (:func:`read_frames`)."""
    return ingest_rows(read_episodes_table(work_dir, split, qa_view))


def read_episodes_table(work_dir: str | Path, split: str, qa_view: bool = False,
                        frames: bool = False) -> pa.Table:
    """The split's episodes table as Arrow, with the full ``episode`` or (``qa_view``) that view,
    and with ``frames`` where asked for and ingested. Raises ValueError naming the file when a
    column is missing (a table of an older ingest)."""
    path = episodes_path(work_dir, split)
    skip = {"episode" if qa_view else "qa_view"} | (set() if frames else {"frames"})
    names = [n for n in EPISODES_SCHEMA.names if n not in skip]
    t = read_parquet(path, columns=names)
    missing = [n for n in names if n not in t.column_names and n != "frames"]
    if missing:
        raise ValueError(f"{path}: columns {missing} missing (ingested by an older qagen: ingest again)")
    return t


def ingest_rows(t: pa.Table) -> list[IngestRow]:
    """The rows of (part of) an episodes table; the records it does not hold left None (frames
    are never read here: :func:`frames_of`)."""
    d = t.select([n for n in t.column_names if n != "frames"]).to_pydict()
    none = [None] * t.num_rows
    return [IngestRow(*r) for r in zip(*(d.get(n, none) for n in EPISODES_SCHEMA.names[:-1]), strict=True)]


def read_frames(work_dir: str | Path, split: str) -> dict[str, tuple[str | None, ...]] | None:
    """episode_id → the frame of each of its states, for the ingested episodes whose source named
    them; None where none did (or the table was ingested before frames were)."""
    path = episodes_path(work_dir, split)
    if "frames" not in pq.read_schema(path).names:
        return None
    return frames_of(read_parquet(path, columns=["episode_id", "status", "frames"]))


def frames_of(t: pa.Table) -> dict[str, tuple[str | None, ...]] | None:
    """:func:`read_frames` of (part of) an episodes table read with its frames."""
    if "frames" not in t.column_names:
        return None
    cols = (t.column(c).to_pylist() for c in ("episode_id", "status", "frames"))
    out = {e: tuple(f) for e, st, f in zip(*cols, strict=True) if st == "ok" and f is not None}
    return out or None


def iter_ok_episodes(work_dir: str | Path, split: str) -> Iterator[Episode]:
    for r in read_episodes(work_dir, split):
        if r.status == "ok":
            yield r.load()


def ingest_stamp(work_dir: str | Path, split: str) -> dict:
    return read_json(episodes_path(work_dir, split).with_suffix(".json"))


__all__ = [
    "EPISODES_SCHEMA",
    "IngestRow",
    "frames_of",
    "ingest_rows",
    "read_episodes_table",
    "episodes_table",
    "episodes_path",
    "ingest",
    "ingest_stamp",
    "iter_ok_episodes",
    "read_episodes",
    "read_frames",
]
