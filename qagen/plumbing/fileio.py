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


def write_parquet(target: str | os.PathLike, table: pa.Table, **kwargs: Any) -> None:
    """Write a Parquet file atomically. Defaults favour small, reproducible files."""
    opts = {"compression": "zstd", "compression_level": 9, "write_statistics": True}
    opts.update(kwargs)
    with atomic_path(target) as tmp:
        pq.write_table(table, tmp, **opts)
