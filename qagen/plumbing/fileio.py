"""Atomic file writes: everything goes to a temp file beside the target, then ``os.replace``.

A crash mid-write leaves the old file (or nothing), never a truncated one.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import orjson
import pyarrow as pa
import pyarrow.parquet as pq

from .errors import CorruptFile, DiskFull


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a temp path in the target's folder; rename it over the target on success."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; outputs are meant to be shared
        os.replace(tmp, target)
    except BaseException as e:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if is_disk_full(e):
            raise DiskFull(f"{target}: no space left on the device (nothing of it was kept); free some "
                           "space and run it again") from e
        raise


def is_disk_full(e: BaseException) -> bool:
    """ENOSPC, also as Arrow reports it (an OSError whose errno is only in the message)."""
    return isinstance(e, OSError) and (e.errno == errno.ENOSPC or "No space left on device" in str(e))


def write_bytes(target: str | os.PathLike, data: bytes) -> None:
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)


def write_json(target: str | os.PathLike, obj: Any) -> None:
    """Pretty, key-sorted JSON with a trailing newline (stable bytes for stable input)."""
    write_bytes(target, orjson.dumps(obj, option=orjson.OPT_INDENT_2 | orjson.OPT_SORT_KEYS) + b"\n")


def read_json(path: str | os.PathLike) -> Any:
    return orjson.loads(Path(path).read_bytes())


def decoded(t: pa.Table) -> pa.Table:
    """``t`` with each dictionary-encoded column (and list of them) plain, as the file has it."""

    def plain(a: pa.ChunkedArray) -> pa.ChunkedArray:
        kind = a.type
        if pa.types.is_dictionary(kind):
            return a.cast(kind.value_type)
        if pa.types.is_list(kind) and pa.types.is_dictionary(kind.value_type):
            return a.cast(pa.list_(kind.value_type.value_type))
        return a

    return pa.table([plain(c) for c in t.columns], names=t.column_names)


def read_parquet(path: str | os.PathLike, columns: list[str] | None = None,
                 read_dictionary: list[str] | None = None) -> pa.Table:
    """One Parquet file (what it has of ``columns`` and ``read_dictionary``), read without the dataset
    layer that ``pq.read_table`` goes through: its first use in a process costs ~0.2 s, paid
    again in every build worker."""
    try:
        if read_dictionary:  # only the columns it has: pyarrow fails on a missing one
            have = set(pq.read_schema(path).names)
            read_dictionary = [c for c in read_dictionary if c.split(".", 1)[0] in have]
        with pq.ParquetFile(path, read_dictionary=read_dictionary) as f:
            if columns is not None:
                have = set(f.schema_arrow.names)
                columns = [c for c in columns if c in have]
            return f.read(columns=columns)
    except FileNotFoundError:
        raise
    except (pa.ArrowException, OSError) as e:  # truncated or overwritten: say which file
        raise CorruptFile(path) from e


_PARQUET_OPTS = {"compression": "zstd", "compression_level": 9, "write_statistics": True}


def write_parquet(target: str | os.PathLike, table: pa.Table, **kwargs: Any) -> None:
    """Write a Parquet file atomically. Defaults favour small, reproducible files."""
    with atomic_path(target) as tmp:
        pq.write_table(table, tmp, **(_PARQUET_OPTS | kwargs))


class ParquetStream:
    """A Parquet file written atomically a row group at a time, as its rows come (:meth:`write`,
    then :meth:`close`, which renames it into place; :meth:`abort` leaves nothing). Each group's
    rows are made one chunk just before they are written, so the bytes are those of
    :func:`write_parquet` of all the rows with the same ``row_group_size``, however they came, and
    no more than a group's rows are copied or held at a time."""

    def __init__(self, target: str | os.PathLike, schema: pa.Schema, row_group_size: int,
                 **kwargs: Any) -> None:
        self.rows, self._size, self._schema = 0, row_group_size, schema  # rows: written so far
        self._parts: list[pa.Table] = []
        self.held = 0  # rows given, not yet written
        self._stack = contextlib.ExitStack()
        tmp = self._stack.enter_context(atomic_path(target))
        self._writer = pq.ParquetWriter(tmp, schema, **(_PARQUET_OPTS | kwargs))

    def __enter__(self) -> ParquetStream:
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is None:
            self.close()
        else:
            self._end(exc)

    def write(self, table: pa.Table) -> None:
        self._parts.append(table)
        self.held += table.num_rows
        try:
            while self.held >= self._size:
                self._group(self._size)
        except BaseException as e:
            self._end(e)
            raise

    def close(self) -> None:
        try:
            if self.held or not self.rows:
                self._group(self.held)
            self._writer.close()
        except BaseException as e:
            self._end(e)
            raise
        self._stack.close()

    def abort(self) -> None:
        """Leave nothing of the file (a stage that fails elsewhere)."""
        self._end(RuntimeError("aborted"))

    def _end(self, e: BaseException) -> None:
        """Remove the temp file; a full disk raises ``DiskFull`` naming the target (atomic_path)."""
        with contextlib.suppress(Exception):
            self._writer.close()
        self._stack.__exit__(type(e), e, e.__traceback__)

    def _group(self, n: int) -> None:
        rows = pa.concat_tables(self._parts) if self._parts else self._schema.empty_table()
        group, rest = rows.slice(0, n).combine_chunks(), rows.slice(n)
        self._parts, self.held = ([rest] if rest.num_rows else []), rest.num_rows
        self._writer.write_table(group, row_group_size=self._size)
        self.rows += n
