"""Tests that tamper with a built release as a careful tamperer would: the whole row edited (its
question shard's columns and its annotation shard's, written back each in its own file), then
every checksum the manifests hold made to match again, so only the validator's own checks can tell."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from qagen.plumbing.fileio import read_json, write_json, write_parquet
from qagen.plumbing.schema import ANNOTATIONS_DIR


def _pair(folder: Path, shard: str) -> Path | None:
    a = folder / ANNOTATIONS_DIR / shard
    return a if a.is_file() else None


def read_rows(folder: Path, shard: str = "valid_seen/part-00000.parquet") -> list[dict]:
    """The rows of one question shard with their annotation columns (where the release has them)."""
    t = pq.read_table(folder / shard)
    a = _pair(folder, shard)
    if a is not None:
        at = pq.read_table(a)
        for c in at.schema.names[1:]:
            t = t.append_column(c, at.column(c))
    return t.to_pylist()


def write_rows(folder: Path, rows: list[dict], shard: str = "valid_seen/part-00000.parquet") -> list[Path]:
    """Write ``rows`` back into the question shard and its annotation shard, each with its own
    columns and types; the files written."""
    written = []
    for p in filter(None, (folder / shard, _pair(folder, shard))):
        schema = pq.read_schema(p).remove_metadata()
        write_parquet(p, pa.Table.from_pylist([{c: r[c] for c in schema.names} for r in rows], schema=schema))
        written.append(p)
    return written


def edit_rows(folder: Path, fn, shard: str = "valid_seen/part-00000.parquet"):
    """Apply ``fn`` to the rows (as :func:`read_rows` gives them), write them back; ``fn``'s result."""
    rows = read_rows(folder, shard)
    out = fn(rows)
    write_rows(folder, rows, shard)
    return out


def reseal(folder: Path) -> None:
    """Every shard's sha256 and row count in ``folder``'s manifest as the files now are, and, for a
    config folder inside a release, that manifest's sha256 in the release's."""
    m = read_json(folder / "manifest.json")
    for key in ("shards", "annotation_shards", "episode_shards"):
        for s in m.get(key, []):
            p = folder / s["path"]
            s["sha256"] = hashlib.sha256(p.read_bytes()).hexdigest()
            s["rows"] = pq.read_metadata(p).num_rows
    write_json(folder / "manifest.json", m)
    top = folder.parent / "manifest.json"
    if top.is_file() and folder.name in read_json(top).get("configs", {}):
        t = read_json(top)
        sub = (folder / "manifest.json").read_bytes()
        t["configs"][folder.name]["sha256"] = hashlib.sha256(sub).hexdigest()
        write_json(top, t)


def split_table(folder: Path, split: str) -> pa.Table:
    """A split's whole rows, question and annotation columns, as the release tools read them."""
    from qagen.release.stats import read_split

    return read_split(folder, split)
