"""How a split's rows become ``<split>/part-NNNNN.parquet`` shards.

A shard holds rows ``[j·ROWS_PER_SHARD, (j+1)·ROWS_PER_SHARD)`` of the split in question_id
order, in row groups of ROW_GROUP_SIZE rows, each written from a single Arrow chunk (the
Parquet writer starts a data page where a chunk starts), so a shard's bytes depend on its
rows only, never on how many chunks of episodes they were generated in.
"""

from __future__ import annotations

import hashlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pyarrow as pa

from qagen.plumbing.executor import default_workers
from qagen.plumbing.fileio import ParquetStream
from qagen.plumbing.schema import ANNOTATION_COLUMNS, ANNOTATIONS_DIR, stored_columns

ROWS_PER_SHARD = 250_000
ROW_GROUP_SIZE = 50_000
# Columns with few distinct values: Parquet dictionary pages keep them tiny.
DICT_COLUMNS = ["split", "episode_id", "task_path", "scene", "task_type", "qtype", "category", "answer"]
# zstd 3 writes the corpus ~4x faster than 9 for ~15% more bytes (the release stays a few MB).
ZSTD_LEVEL = 3


def sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def shard_path(split: str, j: int, folder: str = "") -> str:
    return f"{folder}{split}/part-{j:05d}.parquet"


def shard_count(rows: int) -> int:
    """Shards of a split with ``rows`` rows (an empty split still has one, empty, shard)."""
    return max(1, -(-rows // ROWS_PER_SHARD))


def write_shard(out: Path, split: str, j: int, rows: pa.Table, folder: str = "") -> dict[str, Any]:
    """Write shard j of a split (atomically) into ``<folder><split>/``; return its manifest entry."""
    rel = shard_path(split, j, folder)
    with ParquetStream(out / rel, rows.schema, ROW_GROUP_SIZE, compression_level=ZSTD_LEVEL,
                       use_dictionary=[c for c in DICT_COLUMNS if c in rows.schema.names]) as f:
        f.write(rows)
    return {"path": rel, "split": split, "rows": rows.num_rows, "sha256": sha256_file(out / rel)}


def write_shards(out: Path, split: str, table: pa.Table, folder: str = "") -> list[dict[str, Any]]:
    """Write a whole split's table (in question_id order) as its shards in ``<folder><split>/``, in
    threads (Arrow compresses without the GIL)."""
    remove_shards(out, folder + split)
    parts = [(j, table.slice(j * ROWS_PER_SHARD, ROWS_PER_SHARD)) for j in range(shard_count(table.num_rows))]
    with ThreadPoolExecutor(max_workers=min(len(parts), default_workers())) as pool:
        return list(pool.map(lambda jp: write_shard(out, split, *jp, folder=folder), parts))


def write_split(out: Path, split: str, table: pa.Table) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """A split's rows (every column of the row schema) as its question shards, which hold what a
    model may read and the answer, and its annotation shards (``annotations/<split>/``, the same
    rows in the same order: ``question_id`` and the analysis columns); their manifest entries."""
    questions, annotations = stored_columns(table.schema.names, ANNOTATION_COLUMNS)
    return (write_shards(out, split, table.select(questions)),
            write_shards(out, split, table.select(annotations), folder=f"{ANNOTATIONS_DIR}/"))


def remove_shards(out: Path, split: str) -> None:
    """Remove a split's old shards: a smaller rebuild must not leave stale ones behind."""
    d = out / split
    if d.exists():
        for old in d.glob("part-*.parquet"):
            old.unlink()


__all__ = ["DICT_COLUMNS", "ROWS_PER_SHARD", "ROW_GROUP_SIZE", "ZSTD_LEVEL", "remove_shards",
           "sha256_file", "shard_count", "shard_path", "write_shard", "write_shards", "write_split"]
