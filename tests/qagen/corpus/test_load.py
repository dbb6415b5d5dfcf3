"""A split's episodes loaded a chunk at a time from its tables (``SplitTables``) are the episodes
loaded whole, and a chunk carries only its own rows."""

from __future__ import annotations

import pickle

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from qagen.corpus import episode_rows as er
from qagen.corpus.build import build
from qagen.corpus.episode_rows import EPISODE_DICT_COLUMNS, EpisodeShards, episode_table
from qagen.corpus.load import SplitTables, load_split
from qagen.plumbing.fileio import read_json, write_parquet

SPLITS = ("train", "valid_seen", "valid_unseen")


@pytest.mark.parametrize("size", [1, 3, 7, 10_000])
def test_chunks_load_the_episodes_of_the_whole(replay, size):
    for split in SPLITS:
        whole = load_split(replay, split)
        tables = SplitTables.read(replay, split)
        parts = [tables.chunk(lo, min(lo + size, len(tables))).load() for lo in range(0, len(tables), size)]
        assert [u for p in parts for u in p.usable] == whole.usable and whole.usable, split
        excluded = sorted((x for p in parts for x in p.excluded),
                          key=lambda x: (x["task_path"], x["episode_id"]))
        assert excluded == whole.excluded, split
        assert {k: v for p in parts for k, v in p.states.items()} == whole.states, split


def test_the_tables_are_sorted_by_episode_whatever_the_files_order(replay, tmp_path):
    import shutil

    shutil.copytree(replay, tmp_path / "r")
    for sub in ("episodes", "states"):  # the same rows, backwards
        p = tmp_path / "r" / sub / "train.parquet"
        t = pq.read_table(p)
        pq.write_table(t.take(pa.array(range(t.num_rows - 1, -1, -1))), p)
    assert load_split(tmp_path / "r", "train") == load_split(replay, "train")
    tables = SplitTables.read(tmp_path / "r", "train")
    ids = tables.episodes.column("episode_id").to_pylist()
    assert ids == sorted(ids)
    assert tables.chunk(0, 2).load().usable == load_split(replay, "train").usable[:2]


def test_a_chunk_holds_its_own_rows_and_its_strings_plain(replay):
    tables = SplitTables.read(replay, "train")
    chunk = tables.chunk(1, 2)
    (eid,) = chunk.episodes.column("episode_id").to_pylist()
    lo, hi = tables.state_rows[eid]
    assert chunk.states.num_rows == hi - lo and chunk.state_rows == {eid: (0, hi - lo)}
    # a slice pickles the whole table's buffers: a chunk's result sent to the parent carried them
    assert len(pickle.dumps(chunk.states)) * 4 < len(pickle.dumps(tables.states.slice(lo, hi - lo)))
    plain = pq.read_table(replay / "states" / "train.parquet", columns=chunk.states.column_names)
    assert chunk.states.equals(plain.slice(lo, hi - lo))  # the file's plain strings, not dictionaries


def test_episode_rows_streamed_in_pieces_are_the_shards_of_the_whole(replay, tmp_path, monkeypatch):
    se = load_split(replay, "train")
    table = episode_table(replay, "train", se.usable)
    monkeypatch.setattr(er, "ROWS_PER_SHARD", 50)
    monkeypatch.setattr(er, "ROW_GROUP_SIZE", 16)
    assert table.num_rows > 120 and table.num_rows % 50
    shards = EpisodeShards(tmp_path / "s", "train")
    for lo in range(0, table.num_rows, 7):
        shards.add(table.slice(lo, 7))
    entries = shards.close()
    assert [e["rows"] for e in entries] == [50] * (table.num_rows // 50) + [table.num_rows % 50]
    for j, e in enumerate(entries):  # each shard: the whole's rows j*50.., written at once
        ref = tmp_path / "ref" / f"{j}.parquet"
        write_parquet(ref, table.slice(j * 50, 50), use_dictionary=EPISODE_DICT_COLUMNS, row_group_size=16,
                      compression_level=er.ZSTD_LEVEL)
        assert (tmp_path / "s" / e["path"]).read_bytes() == ref.read_bytes(), j
    empty = EpisodeShards(tmp_path / "e", "train").close()  # an empty split still has its one shard
    assert [e["rows"] for e in empty] == [0]
    assert pq.read_table(tmp_path / "e" / empty[0]["path"]).num_rows == 0


def test_the_build_writes_its_episode_shards_as_a_whole_split_would(replay, tmp_path, monkeypatch):
    monkeypatch.setattr(er, "ROWS_PER_SHARD", 40)
    monkeypatch.setattr(er, "ROW_GROUP_SIZE", 16)
    build(replay, tmp_path / "b", alfred=False, progress=False, workers=2)
    m = read_json(tmp_path / "b" / "manifest.json")
    for split in SPLITS:
        entries = [e for e in m["episode_shards"] if e["split"] == split]
        got = pa.concat_tables([pq.read_table(tmp_path / "b" / e["path"]) for e in entries])
        whole = episode_table(replay, split, load_split(replay, split).usable)
        assert [e["rows"] for e in entries] == [min(40, whole.num_rows - 40 * j) for j in range(len(entries))]
        assert got.to_pylist() == whole.to_pylist(), split


def _states_counted(rows: list[dict]) -> dict:
    """episode_states_of, written plainly: each episode's states in order, and per type (in name
    order) every state that lists it, once per listing."""
    out: dict = {}
    for r in sorted(rows, key=lambda r: (r["episode_id"], r["state_idx"])):
        hi, seen = out.setdefault(r["episode_id"], ([], {}))
        hi.append(r["high_idx"])
        for t in r["visible_types"] or ():
            seen.setdefault(t, []).append(r["state_idx"])
    return {e: (tuple(h), {t: tuple(v) for t, v in sorted(s.items())}) for e, (h, s) in sorted(out.items())}


@pytest.mark.parametrize("seed", range(5))
def test_episode_states_are_each_types_states_in_order_whatever_the_rows_order(seed):
    import numpy as np

    from qagen.corpus.visibility import episode_states_of

    rng = np.random.default_rng(seed)
    names = ["Apple", "Bowl", "apple", "CounterTop", "Ä", "Mug", "Bread"]  # code-point order
    rows = [{"episode_id": f"ep{e:02d}", "state_idx": k, "high_idx": int(k // 3),
             "visible_types": (None if rng.random() < 0.05 else
                               [names[i] for i in rng.integers(0, len(names), rng.integers(0, 5))])}
            for e in rng.permutation(12) for k in range(int(rng.integers(1, 9)))]
    order = rng.permutation(len(rows))
    t = pa.Table.from_pylist([rows[i] for i in order])
    got = episode_states_of(t, "states.parquet")
    assert list(got) == sorted(got)
    assert {e: (s.high_idx, s.seen_at) for e, s in got.items()} == _states_counted(rows)
    assert all(list(s.seen_at) == sorted(s.seen_at) for s in got.values())
    # a missing state is named, with its episode: the first in id order that has one
    gap = [r for r in rows if not (r["episode_id"] in ("ep03", "ep07") and r["state_idx"] == 0)]
    with pytest.raises(ValueError, match=r"states.parquet: episode ep03: state_idx is not 0\.\."):
        episode_states_of(pa.Table.from_pylist(gap), "states.parquet")
