"""The release's second config: ``episodes/<split>/part-NNNNN.parquet``, one row per replay state.

What a model with perfect perception would know of an episode, state by state: the plan step
(``high_idx``) and the low action taken from the state with its target types, the agent's pose,
the types (and objectIds) surely seen there and the types that may be in view but are not surely
seen, and the ALFRED frame that shows the state (:mod:`qagen.sources.frames`). Never the plan's
text, an annotation, or any answer: an object question is answered from ``seen_types`` alone,
and the rows hold no sentence to read a summary or a step's words off.

``seen_types`` is the replay's ``visible_types`` of the state, so the union over an episode's
states is ``Visibility.seen``, the types the corpus answers "yes" about; a type's
``Visibility.state`` is uncertain exactly when it is in some state's ``uncertain_types`` and in no
state's ``seen_types``. ``uncertain_types`` of a state: the types of the objects near the view
there (the replay's ``near_objects``) and the scene's types without a known position, less
what is surely seen there. Rows are in (episode_id, state_idx) order, so a question row's
``evidence_states`` index its episode's rows.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from qagen.plumbing.fileio import ParquetStream, read_parquet
from qagen.plumbing.schema import EPISODE_ARROW_SCHEMA, EPISODES_DIR
from qagen.plumbing.text import object_type
from qagen.sources.replay_tables import states_path

from .load import UsableEpisode
from .shards import ROW_GROUP_SIZE, ROWS_PER_SHARD, ZSTD_LEVEL, sha256_file

EPISODE_DICT_COLUMNS = ["split", "episode_id", "action", "action_targets", "seen_types", "uncertain_types"]
# Replay state columns copied as they are.
_BLOCK = 1 << 16  # states per block of the uncertain types' boolean matrix
_COPIED = ("episode_id", "state_idx", "high_idx", "action", "x", "y", "z", "rotation", "horizon")


def episode_shard_path(split: str, j: int) -> str:
    return f"{EPISODES_DIR}/{split}/part-{j:05d}.parquet"


def _targets(u: UsableEpisode) -> dict[int, list[str]]:
    """low action index → its target types (the episode's interactions; navigation has none)."""
    out = {}
    for a in u.episode.low_actions:
        ids = [i for i in (a.object_id, a.receptacle_object_id) if i]
        if ids:
            out[a.idx] = [object_type(i) for i in ids]
    return out


def episode_table(replay: str | Path, split: str, usable: list[UsableEpisode],
                  frames: dict[str, tuple[str | None, ...]] | None = None) -> pa.Table:
    """The episode rows of a split's usable episodes, in (episode_id, state_idx) order.
    ``frames``: episode_id → the frame of each state (:func:`qagen.sources.frames.split_frames`);
    None: no frame names (a build without ALFRED); an episode whose frames are not one per state
    gets none. The per-state lists are computed on integer codes in numpy: a train split's 333,844
    states as Python lists took 830 MiB and 3 s."""
    return episode_rows(read_parquet(states_path(replay, split), columns=EPISODE_STATE_COLUMNS), split,
                        usable, frames)


# What the rows read of the replay's states table.
EPISODE_STATE_COLUMNS = [*_COPIED, "visible_types", "visible_object_ids", "near_objects"]


def episode_rows(t: pa.Table, split: str, usable: list[UsableEpisode],
                 frames: dict[str, tuple[str | None, ...]] | None = None) -> pa.Table:
    """:func:`episode_table` of (part of) the split's states table (``EPISODE_STATE_COLUMNS``,
    plain): the rows of those of ``usable`` it holds. Rows of consecutive parts, concatenated,
    are the rows of the whole."""
    want = {u.episode.episode_id: u for u in usable}
    t = t.select([c for c in EPISODE_STATE_COLUMNS if c in t.column_names])
    keep = pc.is_in(t.column("episode_id"), value_set=pa.array(sorted(want), pa.string()))
    if not pc.all(keep).as_py():  # each copy of a train split's states is some 200 MiB
        t = t.filter(keep)
    if not t.num_rows:
        return EPISODE_ARROW_SCHEMA.empty_table()
    order = pc.sort_indices(t, [("episode_id", "ascending"), ("state_idx", "ascending")])
    if not np.array_equal(order.to_numpy(), np.arange(t.num_rows)):  # the replay writes them in order
        t = t.take(order)
    eps = pc.dictionary_encode(t.column("episode_id")).combine_chunks()  # sorted: codes ascend
    names = eps.dictionary.to_pylist()
    starts = np.searchsorted(eps.indices.to_numpy(zero_copy_only=False), np.arange(len(names) + 1))
    episodes = [(want[e], int(lo), int(hi)) for e, lo, hi in zip(names, starts[:-1], starts[1:], strict=True)]
    rows = {
        "split": pa.repeat(pa.scalar(split, pa.string()), t.num_rows),
        **{c: t.column(c) for c in _COPIED},
        "action_targets": _action_targets(episodes, t.num_rows),
        "seen_types": t.column("visible_types"),
        "seen_object_ids": t.column("visible_object_ids"),
        "uncertain_types": _uncertain_types(t, episodes),
        "frame": _frames(episodes, frames),
    }
    return pa.table({f.name: _as(rows[f.name], f.type) for f in EPISODE_ARROW_SCHEMA},
                    schema=EPISODE_ARROW_SCHEMA)


def _action_targets(episodes: list[tuple[UsableEpisode, int, int]], n: int) -> pa.Array:
    """Per state, its low action's target types (the episode's interactions; most states none)."""
    counts = np.zeros(n, np.int32)
    values: list[str] = []
    for u, lo, hi in episodes:
        for k, types in sorted(_targets(u).items()):
            if k < hi - lo:
                counts[lo + k] = len(types)
                values += types
    offsets = np.concatenate([[0], np.cumsum(counts, dtype=np.int32)]).astype(np.int32)
    return pa.ListArray.from_arrays(pa.array(offsets), pa.array(values, pa.string()))


def _uncertain_types(t: pa.Table, episodes: list[tuple[UsableEpisode, int, int]]) -> pa.Array:
    """Per state, sorted: the types that may be in view and are not surely seen there, the types
    of its ``near_objects`` and its episode's unplaced types (a replay without ``near_objects``:
    every type of the scene) less its ``visible_types``. Types are codes in the order of their
    sorted names; a block of states × codes is a boolean matrix, read back state by state, so each
    state's names come out sorted."""
    with_near = "near_objects" in t.column_names
    extra = [sorted(u.visibility.unplaced if with_near else u.visibility.scene) for u, _, _ in episodes]
    vis = t.column("visible_types").combine_chunks()
    vis_values = vis.flatten()
    if with_near:
        near = t.column("near_objects").combine_chunks()
        ids = pc.dictionary_encode(near.flatten())
        id_types = [object_type(i) for i in ids.dictionary.to_pylist()]
    else:
        near, id_types = None, []
    vocab = sorted(set(id_types) | {x for xs in extra for x in xs} | set(pc.unique(vis_values).to_pylist()))
    code = {x: k for k, x in enumerate(vocab)}
    width = max(1, len(vocab))
    pairs = []  # (state rows, type codes), each in ascending row order
    if near is not None:
        id_code = np.array([code[x] for x in id_types] or [0], np.int64)
        pairs.append((pc.list_parent_indices(near).to_numpy(),
                      id_code[ids.indices.to_numpy(zero_copy_only=False)]))
    spans = [(lo, hi, np.array([code[x] for x in xs], np.int64))
             for (_, lo, hi), xs in zip(episodes, extra, strict=True) if xs]
    if spans:  # each state of an episode × each of its extra types
        pairs.append((np.concatenate([np.repeat(np.arange(lo, hi), len(c)) for lo, hi, c in spans]),
                      np.concatenate([np.tile(c, hi - lo) for lo, hi, c in spans])))
    vis_enc = pc.dictionary_encode(vis_values)
    vis_code = np.array([code[x] for x in vis_enc.dictionary.to_pylist()] or [0], np.int64)
    seen = (pc.list_parent_indices(vis).to_numpy(), vis_code[vis_enc.indices.to_numpy(zero_copy_only=False)])
    counts, codes = [], []
    for a in range(0, t.num_rows, _BLOCK):  # a block of states × every type, as booleans
        b = min(a + _BLOCK, t.num_rows)
        hit = np.zeros((b - a, width), bool)
        for (r, c), on in [*((p, True) for p in pairs), (seen, False)]:
            i, j = np.searchsorted(r, [a, b])
            hit[r[i:j] - a, c[i:j]] = on
        counts.append(hit.sum(axis=1))
        codes.append(np.nonzero(hit)[1])  # row-major: by state, then by name
    counts_all = np.concatenate(counts) if counts else np.zeros(0, np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts_all)]).astype(np.int32)
    taken = np.concatenate(codes) if codes else np.zeros(0, np.int64)
    return pa.ListArray.from_arrays(pa.array(offsets), pa.array(vocab, pa.string()).take(pa.array(taken)))


def _frames(episodes: list[tuple[UsableEpisode, int, int]],
            frames: dict[str, tuple[str | None, ...]] | None) -> pa.Array:
    """Per state, its frame's name: None without frames, or where an episode's frames are not one
    per state (the source's record and the replayed one disagree)."""
    out: list[str | None] = []
    for u, lo, hi in episodes:
        fs = () if frames is None else frames.get(u.episode.episode_id, ())
        out += fs if len(fs) == hi - lo else [None] * (hi - lo)
    return pa.array(out, pa.string())


def _as(values: Any, kind: pa.DataType) -> pa.Array | pa.ChunkedArray:
    if isinstance(values, (pa.Array, pa.ChunkedArray)):
        return values if values.type == kind else values.cast(kind)
    return pa.array(values, kind)


def write_episode_shards(out: Path, split: str, table: pa.Table) -> list[dict[str, Any]]:
    """Write a split's episode rows as ``episodes/<split>/part-NNNNN.parquet`` (atomically, old
    parts removed first); return their manifest entries."""
    shards = EpisodeShards(out, split)
    shards.add(table)
    return shards.close()


class EpisodeShards:
    """A split's episode rows written as they come, in order, a row group at a time: the same
    files as :func:`write_episode_shards` of all the rows, holding at most a row group's rows."""

    def __init__(self, out: Path, split: str) -> None:
        self.out, self.split = out, split
        self.entries: list[dict[str, Any]] = []
        self._file: ParquetStream | None = None
        d = out / EPISODES_DIR / split
        if d.exists():
            for old in d.glob("part-*.parquet"):
                old.unlink()

    def add(self, table: pa.Table) -> None:
        while table.num_rows:
            f = self._file or self._open()
            n = min(table.num_rows, ROWS_PER_SHARD - f.rows - f.held)
            f.write(table.slice(0, n))
            table = table.slice(n)
            if f.rows + f.held == ROWS_PER_SHARD:
                self._close()

    def close(self) -> list[dict[str, Any]]:
        """Write the last shard (an empty split still has one); return every shard's entry."""
        if self._file is None and not self.entries:
            self._open()
        if self._file is not None:
            self._close()
        return self.entries

    def abort(self) -> None:
        if self._file is not None:
            self._file.abort()
            self._file = None

    def _open(self) -> ParquetStream:
        rel = episode_shard_path(self.split, len(self.entries))
        self._file = ParquetStream(self.out / rel, EPISODE_ARROW_SCHEMA, ROW_GROUP_SIZE,
                                   use_dictionary=EPISODE_DICT_COLUMNS, compression_level=ZSTD_LEVEL)
        return self._file

    def _close(self) -> None:
        f, self._file = self._file, None
        f.close()
        rel = episode_shard_path(self.split, len(self.entries))
        self.entries.append({"path": rel, "split": self.split, "rows": f.rows,
                             "sha256": sha256_file(self.out / rel)})


__all__ = ["EPISODE_STATE_COLUMNS", "EpisodeShards", "episode_rows", "episode_shard_path", "episode_table",
           "write_episode_shards"]
