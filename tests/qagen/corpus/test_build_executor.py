"""Generation on the executor: any number of workers, any chunking, local processes or Ray give
the same bytes, and the same rows as plain ``qagen.generate``."""

from __future__ import annotations

import pyarrow as pa
import pytest

from qagen.corpus import build as build_module  # the module (qagen.build is the function)
from qagen.corpus import buildgen
from qagen.corpus.build import DICT_COLUMNS, build, load_split, split_summary
from qagen.corpus.generate import episode_rng, generate
from qagen.corpus.load import SplitTables
from qagen.corpus.priors import Priors
from qagen.corpus.questions.actions import room_pools
from qagen.corpus.rows import sort_by_question_id
from qagen.plumbing.fileio import ParquetStream, write_parquet
from qagen.plumbing.schema import (
    EITHER_OR_QTYPES,
    QA_ARROW_SCHEMA,
    QUESTION_QTYPES,
    SUMMARY_QTYPES,
    YES_NO_QTYPES,
)

from ..shard_edit import split_table


@pytest.fixture(scope="module")
def single(replay, tmp_path_factory):
    out = tmp_path_factory.mktemp("single")
    build(replay, out, alfred=False, progress=False, workers=1)
    return out


def _files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize(("workers", "chunk"), [(2, buildgen.CHUNK), (3, 7), (2, 1)])
def test_workers_and_chunks_do_not_change_a_byte(replay, single, tmp_path, monkeypatch, workers, chunk):
    # Chunk borders of 7 and 1 episodes fall inside every split and line up with no row group.
    monkeypatch.setattr(buildgen, "CHUNK", chunk)
    build(replay, tmp_path / "par", alfred=False, progress=False, workers=workers)
    assert _files(tmp_path / "par") == _files(single)


def test_ray_executor_gives_the_local_bytes(replay, single, tmp_path):
    pytest.importorskip("ray")
    build(replay, tmp_path / "ray", alfred=False, progress=False, workers=2, executor="ray")
    assert _files(tmp_path / "ray") == _files(single)


def test_cli_takes_the_executor(replay, single, tmp_path):
    from typer.testing import CliRunner

    from qagen.cli import app

    args = ["build", "--replay", str(replay), "--no-ingest", "--no-progress"]
    r = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "c"), "--executor", "local",
                                 "--workers", "2"])
    assert r.exit_code == 0, r.output
    assert _files(tmp_path / "c") == _files(single)
    r = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "d"), "--executor", "slurm"])
    assert r.exit_code == 2 and "unknown executor" in r.output  # a usage error


def test_a_failing_chunk_fails_the_build(replay, tmp_path, monkeypatch):
    def boom(*a, **k):
        raise ValueError("bad episode")

    monkeypatch.setattr(buildgen, "generate_episode", boom)  # forked workers inherit the patch
    with pytest.raises(ValueError, match="bad episode"):
        build(replay, tmp_path / "bad", alfred=False, progress=False, workers=2)
    assert not (tmp_path / "bad" / "manifest.json").exists()


def test_shard_rows_are_plain_generate_rows_sorted(replay, single):
    pri = Priors.load(single / "priors.json")
    for split in ("train", "valid_seen", "valid_unseen"):
        se = load_split(replay, split)
        pool = room_pools(f for _, _, f in se.usable)
        rows = [r for ep, vis, facts in se.usable
                for r in generate(ep, vis, episode_rng(0, ep.episode_id), pri.max_per_type, priors=pri,
                                  pool=pool, facts=facts, states=se.states[ep.episode_id])]
        rows.sort(key=lambda r: r["question_id"])
        got = split_table(single, split).to_pylist()
        assert rows and got == rows, split


def test_fit_and_pools_on_workers_are_the_plain_fit_and_pools(replay):
    from qagen.corpus.prior_fit import compute_priors
    from qagen.corpus.questions.actions import names_step

    splits = ("train", "valid_seen", "valid_unseen")
    usable = {s: load_split(replay, s).usable for s in splits}
    tables = {s: SplitTables.read(replay, s) for s in splits}
    scans = buildgen.scan_splits(tables, fit=True, workers=2)
    assert {s: sc.usable for s, sc in scans.items()} == {s: len(u) for s, u in usable.items()}
    pri, pools = buildgen.fit_and_pools(scans, 10, None, workers=2)
    train = usable["train"]
    assert pri.to_json() == compute_priors([f for _, _, f in train], {e.episode_id: v for e, v, _ in train},
                                           10).to_json()
    asked = 0
    for s, se in usable.items():
        assert pools[s] == room_pools(f for _, _, f in se)
        for _, vis, facts in se:  # what complex yes/no reads from the pool instead of names_step
            for sents in facts.aligned.values():
                for step, sent in zip(facts.steps, sents, strict=True):
                    assert pools[s][vis.room].names(sent, step) == names_step(sent, step)
                    asked += 1
    assert asked
    given, _ = buildgen.fit_and_pools(scans, 10, pri, workers=2)  # given priors are not refitted
    assert given is pri


def _gen_order_table(ids: list[str]) -> pa.Table:
    n = len(ids)
    cols = {c: [""] * n for c in QA_ARROW_SCHEMA.names}
    cols.update(question_id=ids, choices=[[]] * n, objects=[[]] * n, high_idx=[-1] * n,
                annotation_idx=[-1] * n, evidence_states=[[]] * n)
    return pa.table(cols, schema=QA_ARROW_SCHEMA)


def test_sort_falls_back_when_episode_order_is_not_question_id_order():
    # Episodes sorted by id ("a" < "a-b"), but "a-b/..." < "a/..." because "-" sorts before "/".
    ids = ["a/object_yes_no/00", "a/object_yes_no/01", "a-b/object_yes_no/00"]
    got = sort_by_question_id(_gen_order_table(ids))
    assert got.column("question_id").to_pylist() == sorted(ids)
    ordered = sort_by_question_id(_gen_order_table(sorted(ids)))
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
    t = split_table(single, "train")
    assert split_summary(t, QUESTION_QTYPES + SUMMARY_QTYPES) == _summary_by_rows(t)


@pytest.mark.parametrize("cuts", [(7, 157), (64, 128), (1, 2, 3, 200)])
def test_rows_streamed_in_pieces_write_the_bytes_of_one_chunk(single, tmp_path, cuts):
    t = split_table(single, "train").combine_chunks()
    assert t.num_rows > max(cuts) + 64
    opts = {"use_dictionary": DICT_COLUMNS, "compression_level": 3}
    write_parquet(tmp_path / "one.parquet", t, row_group_size=64, **opts)
    with ParquetStream(tmp_path / "stream.parquet", t.schema, 64, **opts) as f:
        for lo, hi in zip((0, *cuts), (*cuts, t.num_rows), strict=True):  # borders off the groups
            f.write(t.slice(lo, hi - lo))
            assert f.held < 64 and f.rows % 64 == 0
    assert (tmp_path / "stream.parquet").read_bytes() == (tmp_path / "one.parquet").read_bytes()


def test_a_stream_that_fails_leaves_nothing(single, tmp_path):
    t = split_table(single, "train")
    with pytest.raises(KeyboardInterrupt), ParquetStream(tmp_path / "x.parquet", t.schema, 64) as f:
        f.write(t)
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_interrupted_after_the_shards_leaves_the_old_release(replay, single, tmp_path, monkeypatch):
    real = build_module._write_splits

    def dying(*a, **k):  # every shard of the new build written, then the interrupt
        real(*a, **k)
        raise KeyboardInterrupt

    out = tmp_path / "copy"
    build(replay, out, alfred=False, progress=False, workers=1)
    before = _files(out)
    monkeypatch.setattr(build_module, "_write_splits", dying)
    with pytest.raises(KeyboardInterrupt):
        build(replay, out, alfred=False, seed=5, progress=False, workers=1, force=True)
    # the new build was staged beside the old one: nothing of it is left, the old one is whole
    assert _files(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy"]
