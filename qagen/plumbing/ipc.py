"""Arrow tables sent back from a worker, each as its own bytes.

A worker's result crosses the pipe as one pickle, and pyarrow unpickles a table's buffers as views
of that one message: a table the parent keeps pins the whole message, what it dropped included (a
build's question rows held their chunk's episodes config rows too, twice the memory they needed).
Packed as Arrow IPC bytes, each table is its own object, of its own size, freed with it."""

from __future__ import annotations

import pyarrow as pa


def pack(t: pa.Table | pa.RecordBatch, compression: str | None = None) -> bytes:
    """``t`` as Arrow IPC bytes; ``compression`` ("lz4", "zstd"): its buffers compressed, for bytes a
    process holds a while (the extended build's train candidates: about a fifth of their size)."""
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, t.schema, options=pa.ipc.IpcWriteOptions(compression=compression)) as w:
        w.write(t)
    return sink.getvalue().to_pybytes()


def unpack(data: bytes) -> pa.Table:
    """The table :func:`pack` packed (its buffers views of ``data``)."""
    return pa.ipc.open_stream(pa.py_buffer(data)).read_all()


__all__ = ["pack", "unpack"]
