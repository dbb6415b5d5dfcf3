"""The parallel build path (worker processes each loading and generating a slice) gives the
same bytes as a single-process build, and the same rows as plain ``qagen.generate``."""

from __future__ import annotations

import dataclasses

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from qagen import buildgen
from qagen.build import DICT_COLUMNS, BuildError, build, load_split, split_summary
from qagen.fileio import write_parquet
from qagen.generate import episode_rng, generate
from qagen.priors import Priors
from qagen.questions import QA, SentencePool
from qagen.schema import EITHER_OR_QTYPES, QA_ARROW_SCHEMA, QUESTION_QTYPES, SUMMARY_QTYPES, YES_NO_QTYPES
from qagen.shards import ROWS_PER_SHARD, chunked_by, shard_owner, shard_plan

from .qa_synth import write_replay


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    return write_replay(tmp_path_factory.mktemp("replay"))


@pytest.fixture(scope="module")
def single(replay, tmp_path_factory):
    out = tmp_path_factory.mktemp("single")
    build(replay, out, alfred=False, progress=False, workers=1)
    return out


def _files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("workers", [2, 3])
def test_worker_count_does_not_change_a_byte(replay, single, tmp_path, workers):
    # Each worker loads and generates its own slice of every split: 2 and 3 workers put the
    # slice borders at different episodes, and none lines up with a shard or row group.
    build(replay, tmp_path / "par", alfred=False, progress=False, workers=workers)
    assert _files(tmp_path / "par") == _files(single)


def test_slices_cover_every_episode_once_in_id_order(replay):
    ids = pq.read_table(replay / "episodes" / "train.parquet", columns=["episode_id"]).column(
        "episode_id").to_pylist()
    slices = buildgen.slice_positions(replay, ["train"], 3)
    got = [ids[i] for sl in slices for i in sl["train"]]
    assert got == sorted(ids)
    assert max(len(sl["train"]) for sl in slices) - min(len(sl["train"]) for sl in slices) <= 1


def test_a_failing_worker_fails_the_build(replay, tmp_path, monkeypatch):
    def boom(self):
        raise ValueError("bad slice")

    monkeypatch.setattr(buildgen.Slice, "load", boom)  # forked workers inherit the patch
    with pytest.raises(BuildError, match="bad slice"):
        build(replay, tmp_path / "bad", alfred=False, progress=False, workers=2)
    assert not (tmp_path / "bad" / "manifest.json").exists()


def test_shard_rows_are_plain_generate_rows_sorted(replay, single):
    pri = Priors.load(single / "priors.json")
    for split in ("train", "valid_seen", "valid_unseen"):
        se = load_split(replay, split)
        pool = SentencePool.build(f for _, _, f in se.usable)
        rows = [r for ep, vis, facts in se.usable
                for r in generate(ep, vis, episode_rng(0, ep.episode_id), 10, priors=pri, pool=pool,
                                  facts=facts)]
        rows.sort(key=lambda r: r["question_id"])
        got = pq.read_table(single / split / "part-00000.parquet").to_pylist()
        assert got == rows, split


def _gen_order_table(ids: list[str]) -> pa.Table:
    n = len(ids)
    cols = {c: [""] * n for c in QA_ARROW_SCHEMA.names}
    cols.update(question_id=ids, choices=[[]] * n, objects=[[]] * n, high_idx=[-1] * n,
                annotation_idx=[-1] * n)
    return pa.table(cols, schema=QA_ARROW_SCHEMA)


def test_sort_falls_back_when_episode_order_is_not_question_id_order():
    # Episodes sorted by id ("a" < "a-b"), but "a-b/..." < "a/..." because "-" sorts before "/".
    ids = ["a/object_yes_no/00", "a/object_yes_no/01", "a-b/object_yes_no/00"]
    got = buildgen.sort_by_question_id(_gen_order_table(ids))
    assert got.column("question_id").to_pylist() == sorted(ids)
    assert got.column("question_id").num_chunks == 1
    ordered = buildgen.sort_by_question_id(_gen_order_table(sorted(ids)))
    assert ordered.column("question_id").to_pylist() == sorted(ids)


def _summary_by_rows(table: pa.Table) -> dict:
    """The split summary counted row by row in Python."""
    counts = {q: 0 for q in QUESTION_QTYPES + SUMMARY_QTYPES}
    balance: dict[str, dict[str, int]] = {}
    for r in table.to_pylist():
        counts[r["qtype"]] += 1
        if r["qtype"] in YES_NO_QTYPES:
            b = balance.setdefault(r["qtype"], {"yes": 0, "no": 0})
            b[r["answer"]] += 1
        elif r["qtype"] in EITHER_OR_QTYPES:
            b = balance.setdefault(r["qtype"], {"first": 0, "second": 0})
            b["first" if r["choices"][0] == r["answer"] else "second"] += 1
    eps = len({r["episode_id"] for r in table.to_pylist()})
    return {"episodes": eps, "rows": table.num_rows, "counts": counts,
            "balance": dict(sorted(balance.items()))}


def test_split_summary_matches_a_row_by_row_count(single):
    t = pq.read_table(single / "train" / "part-00000.parquet")
    assert split_summary(t, QUESTION_QTYPES + SUMMARY_QTYPES) == _summary_by_rows(t)


@pytest.mark.parametrize("stage", ["pool_part", "build_pools", "generate", "give", "write"])
def test_a_worker_failing_after_load_fails_the_build_and_cleans_up(replay, tmp_path, monkeypatch, stage):
    # Later stages run while the parent fits priors or writes shards: their errors still surface.
    def boom(self, *a, **k):
        raise ValueError(f"bad {stage}")

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setenv("TMPDIR", str(scratch))
    monkeypatch.setattr(buildgen.tempfile, "tempdir", None)  # re-read TMPDIR
    monkeypatch.setattr(buildgen.Slice, stage, boom)
    with pytest.raises(BuildError, match=f"bad {stage}"):
        build(replay, tmp_path / "bad", alfred=False, progress=False, workers=2)
    assert not (tmp_path / "bad" / "manifest.json").exists()
    assert list(scratch.iterdir()) == []  # the workers' scratch folder is gone


def test_worker_summaries_add_up_to_the_split_summary(single):
    t = pq.read_table(single / "train" / "part-00000.parquet")
    qtypes = QUESTION_QTYPES + SUMMARY_QTYPES
    eps = sorted(set(t.column("episode_id").to_pylist()))
    halves = [t.filter(pa.compute.is_in(t.column("episode_id"), pa.array(part)))
              for part in (eps[: len(eps) // 3], eps[len(eps) // 3:])]
    assert buildgen.merge_summaries([split_summary(h, qtypes) for h in halves]) == split_summary(t, qtypes)
    qas = [QA(r["qtype"], r["question"], r["answer"], tuple(r["choices"]), tuple(r["objects"]), r["high_idx"],
              r["annotation_idx"]) for r in t.to_pylist()]
    assert buildgen.summarize(qas, len(eps), qtypes) == split_summary(t, qtypes)


def test_pool_parts_merge_into_the_pool_of_all_episodes(replay):
    se = load_split(replay, "train")
    facts = [f for _, _, f in se.usable]
    whole = SentencePool.build(facts)
    cut = len(facts) // 3
    merged = SentencePool.from_parts([SentencePool.part(facts[cut:]), SentencePool.part(facts[:cut])])
    assert merged.by_text == whole.by_text
    assert (merged.described, merged.verb_of) == (whole.described, whole.verb_of)
    assert list(merged.by_text) == sorted(merged.by_text)
    assert all(v == sorted(v) for v in merged.by_text.values())


def test_rows_gathered_in_pieces_write_the_bytes_of_one_chunk(single, tmp_path):
    t = pq.read_table(single / "train" / "part-00000.parquet").combine_chunks()
    pieces = pa.concat_tables([t.slice(0, 7), t.slice(7, 150), t.slice(157)])  # borders off the groups
    assert pieces.column("question").num_chunks == 3
    opts = {"use_dictionary": DICT_COLUMNS, "row_group_size": 64, "compression_level": 3}
    write_parquet(tmp_path / "one.parquet", t, **opts)
    write_parquet(tmp_path / "pieces.parquet", chunked_by(pieces, 64), **opts)
    assert (tmp_path / "one.parquet").read_bytes() == (tmp_path / "pieces.parquet").read_bytes()
    assert [c.num_chunks for c in chunked_by(pieces, 64).columns][0] == -(-t.num_rows // 64)


def test_shard_plan_splits_held_rows_into_shards_and_owners():
    n = ROWS_PER_SHARD
    plan = shard_plan([n - 7, n + 3, 0, 10])  # rows 0..2n+6 held by four workers, one with none
    assert plan == [[(0, 0, n - 7), (1, 0, 7)], [(1, 7, n + 3), (3, 0, 4)], [(3, 4, 10)]]
    assert [shard_owner(p) for p in plan] == [0, 1, 3]  # who holds most of each shard writes it
    assert shard_plan([0, 0]) == [[]] and shard_owner([]) == 0  # an empty split: one empty shard


def test_a_split_gathered_when_workers_rows_may_not_follow_gives_the_same_bytes(replay, single, tmp_path,
                                                                               monkeypatch):
    real = buildgen.Slice.generate

    def unsure(self, split, g):  # as if ids like "a" and "a-b" made the order uncertain
        return dataclasses.replace(real(self, split, g), ordered=False)

    monkeypatch.setattr(buildgen.Slice, "generate", unsure)
    build(replay, tmp_path / "gathered", alfred=False, progress=False, workers=2)
    assert _files(tmp_path / "gathered") == _files(single)
