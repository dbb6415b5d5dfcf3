"""qagen build / qagen validate on hand-made episodes: shards, manifest, rebuilds, tampering, CLI."""

from __future__ import annotations

import hashlib
import shutil

import orjson
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qagen.cli import app
from qagen.corpus import buildgen
from qagen.corpus.build import build
from qagen.plumbing.errors import UsageError
from qagen.plumbing.fileio import write_json, write_parquet
from qagen.release.validate import validate

from ..shard_edit import edit_rows, read_rows, reseal, split_table


def _files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _copy(release, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(release, dst)
    return dst


def test_release_layout_and_validates(release, replay):
    m = orjson.loads((release / "manifest.json").read_bytes())
    assert {s["path"] for s in m["shards"]} == {"train/part-00000.parquet", "valid_seen/part-00000.parquet",
                                                "valid_unseen/part-00000.parquet", "ood/part-00000.parquet"}
    t = split_table(release, "train")
    ids = t.column("question_id").to_pylist()
    assert ids == sorted(ids)
    meta = pq.ParquetFile(release / "train/part-00000.parquet").metadata
    assert meta.row_group(0).column(0).compression == "ZSTD"
    assert m["splits"]["ood"]["counts"] == {"ood_ordinary": 50, "ood_extraordinary": 50}
    priors_sha = hashlib.sha256((release / "priors.json").read_bytes()).hexdigest()
    assert m["inputs"]["priors"]["sha256"] == priors_sha
    for q, b in m["splits"]["valid_seen"]["balance"].items():
        if "yes" in b:
            assert b["yes"] == b["no"], q
    report = validate(release, replay=replay)
    assert report.ok, report.text()
    assert report.checked["rederived_rows"] == sum(s["rows"] for k, s in m["splits"].items() if k != "ood")


def test_rebuild_is_byte_identical(release, replay, tmp_path):
    build(replay, tmp_path / "again", alfred=False, progress=False)
    assert _files(tmp_path / "again") == _files(release)


def test_valid_rebuild_from_release_priors_reproduces_valid_shards(release, replay, tmp_path):
    build(replay, tmp_path / "v", alfred=False, splits=["valid_seen", "valid_unseen"],
          priors=release / "priors.json", progress=False)
    for s in ("valid_seen", "valid_unseen"):
        assert (tmp_path / "v" / s / "part-00000.parquet").read_bytes() == \
            (release / s / "part-00000.parquet").read_bytes()
    assert validate(tmp_path / "v").ok


def test_valid_only_build_needs_priors(replay, tmp_path):
    with pytest.raises(UsageError, match="priors"):
        build(replay, tmp_path / "v", alfred=False, splits=["valid_seen"], progress=False)
    assert not (tmp_path / "v").exists()


def test_holdout_drops_summaries_of_the_set(replay, release, tmp_path):
    t = split_table(release, "valid_seen")
    eid = t.column("episode_id")[0].as_py()
    write_json(tmp_path / "holdout.json", {"sets": [{"id": 0, "types": [], "words": [],
                                                     "episodes": {"valid_seen": [eid]}}]})
    m = build(replay, tmp_path / "h", alfred=False, priors=release / "priors.json", splits=["valid_seen"],
              holdout=tmp_path / "holdout.json", holdout_set=0, progress=False)
    h = split_table(tmp_path / "h", "valid_seen").to_pylist()
    assert not [r for r in h if r["episode_id"] == eid and r["qtype"].endswith("summary")]
    assert [r for r in h if r["episode_id"] == eid and r["qtype"] == "object_yes_no"]
    assert m["holdout"]["set"] == 0
    assert validate(tmp_path / "h", replay=replay).ok


def test_interrupted_build_leaves_nothing_that_validates(replay, release, tmp_path, monkeypatch):
    out = _copy(release, tmp_path)  # a finished release, rebuilt and interrupted half way
    real = buildgen.generate_rows

    def dying(*a, **k):  # every question of the new build drawn, then the interrupt
        real(*a, **k)
        raise KeyboardInterrupt

    monkeypatch.setattr("qagen.corpus.build.generate_rows", dying)
    before = _files(out)
    with pytest.raises(KeyboardInterrupt):
        build(replay, out, alfred=False, seed=5, progress=False, force=True)
    # the new build was written beside the release: the release is as it was, nothing else left
    assert _files(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]


def _tamper_rows(root, fn):
    edit_rows(root, fn)
    return root


def _fix_checksum(root, _):
    reseal(root)


def test_validate_rejects_changed_answer(release, replay, tmp_path):
    root = _copy(release, tmp_path)

    def flip(rows):
        r = next(r for r in rows if r["qtype"] == "simple_just_after")
        r["answer"] = "go to the fridge" if r["answer"] != "go to the fridge" else "go to the sink basin"

    p = _tamper_rows(root, flip)
    assert any("sha256" in x for x in validate(root).problems)
    _fix_checksum(root, p)
    assert validate(root).ok  # well-formed: only the sources can tell
    report = validate(root, replay=replay)
    assert not report.ok and any("answer should be" in x for x in report.problems)


def test_validate_rejects_flipped_yes_no_balance(release, tmp_path):
    root = _copy(release, tmp_path)

    def flip(rows):
        next(r for r in rows if r["qtype"] == "object_yes_no" and r["answer"] == "no")["answer"] = "yes"

    _fix_checksum(root, _tamper_rows(root, flip))
    assert any("yes/no" in x for x in validate(root).problems)


def test_validate_rejects_duplicate_id(release, tmp_path):
    root = _copy(release, tmp_path)

    def dup(rows):
        rows[1]["question_id"] = rows[0]["question_id"]

    _fix_checksum(root, _tamper_rows(root, dup))
    assert any("not unique" in x for x in validate(root).problems)


def test_validate_rejects_paths_escaping_the_release(release, tmp_path):
    root = _copy(release, tmp_path)
    m = orjson.loads((root / "manifest.json").read_bytes())
    m["shards"][0]["path"] = "../outside/part-00000.parquet"
    write_json(root / "manifest.json", m)
    report = validate(root)
    assert not report.ok
    assert any("escapes" in x or "pattern" in x or "does not match" in x for x in report.problems)
    m["shards"][0]["path"] = "train/../../outside.parquet"
    write_json(root / "manifest.json", m)
    assert not validate(root).ok


def test_validate_rejects_a_bad_row_value(release, tmp_path):
    root = _copy(release, tmp_path)

    def bad(rows):
        r = next(r for r in rows if r["qtype"] == "object_either_or")
        r["answer"] = "a unicorn"

    _fix_checksum(root, _tamper_rows(root, bad))
    assert any("either/or" in x for x in validate(root).problems)


def test_cli_build_and_validate(replay, tmp_path):
    runner = CliRunner()
    r = runner.invoke(app, ["build", "--replay", str(replay), "--out", str(tmp_path / "c"), "--no-ingest",
                            "--max-per-type", "4", "--seed", "3", "--no-progress"])
    assert r.exit_code == 0, r.output
    assert "train:" in r.output
    r = runner.invoke(app, ["validate", str(tmp_path / "c"), "--json", "--replay", str(replay)])
    assert r.exit_code == 0, r.output
    assert orjson.loads(r.stdout)["ok"] is True
    (tmp_path / "c/manifest.json").unlink()
    r = runner.invoke(app, ["validate", str(tmp_path / "c")])
    assert r.exit_code == 1 and "missing" in r.output
    r = runner.invoke(app, ["build", "--replay", str(tmp_path / "nowhere"), "--out", str(tmp_path / "d"),
                            "--no-ingest"])
    assert r.exit_code == 1 and "error:" in r.output


def test_sources_without_a_replay_folder_are_a_problem_of_the_report_not_a_crash(release, tmp_path):
    """Re-deriving needs the replay folder: the sources alone say so in the report (exit 1), and
    the rest is checked as without them."""
    report = validate(release, alfred=tmp_path)
    assert not report.ok and report.problems == [
        "re-deriving answers needs --replay (the replay folder the release was built from)"]
    assert report.checked["rows"] == validate(release).checked["rows"]
    r = CliRunner().invoke(app, ["validate", str(release), "--alfred", str(tmp_path)])
    assert r.exit_code == 1 and "needs --replay" in r.output and "Traceback" not in r.output


@pytest.mark.parametrize("cmd", ["build", "validate"])
def test_help_has_an_example(cmd):
    r = CliRunner().invoke(app, [cmd, "--help"])
    assert r.exit_code == 0 and "Example:" in r.output


def test_a_cap_over_100_still_builds_in_question_id_order(replay, tmp_path):
    # Past two digits "…/100" sorts before "…/11": rows are then put in order by their ids.
    out = tmp_path / "cap"
    m = build(replay, out, alfred=False, max_per_type=101, progress=False, workers=2)
    assert m["max_per_type"] == 101
    assert validate(out).ok
    ids = pq.read_table(out / "train").column("question_id").to_pylist()
    assert ids == sorted(ids)


def test_manifest_records_the_replay_model_version(replay, tmp_path):
    from qagen.sources.replay_tables import scenes_path, states_path

    rp = tmp_path / "replay"
    shutil.copytree(replay, rp)
    # no stamp and no model_version in the scenes: the manifest says nothing
    m = build(rp, tmp_path / "a", alfred=False, progress=False, include_ood=False)
    assert all("replay_model_version" not in e for e in m["inputs"]["replay"].values())
    # the scenes' model_version (ok rows) when the stamp has none
    sc = pq.read_table(scenes_path(rp, "valid_seen"))
    if "model_version" in sc.schema.names:
        sc = sc.drop_columns(["model_version"])
    sc = sc.append_column("model_version", pa.array(["5"] * sc.num_rows))
    write_parquet(scenes_path(rp, "valid_seen"), sc)
    # the states stamp wins
    write_json(states_path(rp, "train").with_suffix(".json"),
               {"replay_version": "1", "replay_model_version": "7", "backend": "geometry"})
    m = build(rp, tmp_path / "b", alfred=False, progress=False, include_ood=False)
    versions = {s: e.get("replay_model_version") for s, e in m["inputs"]["replay"].items()}
    assert versions == {"train": "7", "valid_seen": "5", "valid_unseen": None}
    assert validate(tmp_path / "b").ok  # the field fits the manifest schema


@pytest.mark.parametrize(("workers", "chunk"), [(1, 256), (2, 1), (2, 3)])
def test_validate_reports_rows_the_sources_lack_in_the_rows_order(release, replay, tmp_path, monkeypatch,
                                                                    workers, chunk):
    from qagen.release import rederive as rederive_module

    monkeypatch.setattr(rederive_module, "CHUNK", chunk)
    root = _copy(release, tmp_path)
    rows = read_rows(root)
    eids = list(dict.fromkeys(r["episode_id"] for r in rows))
    assert len(eids) >= 3
    gone = eids[1]  # an episode the sources no longer have, between two that they do

    def flip(rows):
        for e in (eids[0], eids[2]):
            r = next(r for r in rows if r["episode_id"] == e and r["qtype"] == "simple_just_after")
            r["answer"] = "go to the fridge" if r["answer"] != "go to the fridge" else "go to the sink basin"
            # a complex negative no episode wrote: caught only with the whole split's sentences
            r = next(r for r in rows if r["episode_id"] == e and r["qtype"] == "complex_action_yes_no"
                     and r["answer"] == "no")
            r["question"] = "did you juggle three apples by the window?"

    _fix_checksum(root, _tamper_rows(root, flip))
    shutil.copytree(replay, tmp_path / "r")
    p = tmp_path / "r" / "episodes" / "valid_seen.parquet"
    t = pq.read_table(p)
    pq.write_table(t.filter(pc.not_equal(t.column("episode_id"), gone)), p)
    report = validate(root, replay=tmp_path / "r", workers=workers)
    mine = [x for x in report.problems if x.split("/", 1)[0] in eids[:3]]
    lost = [f"{r['question_id']}: episode not usable in the sources" for r in rows if r["episode_id"] == gone]
    assert lost and set(lost) <= set(mine)
    order = {r["question_id"]: i for i, r in enumerate(rows)}
    at = [order[x.split(":", 1)[0]] for x in mine]
    assert at == sorted(at) and len(mine) == len(lost) + 4  # the four tampered rows, in the rows' order
    assert sum("negative sentence comes from no other episode" in x for x in mine) == 2


@pytest.mark.parametrize("chunk", [1, 2])
def test_rederive_reads_the_whole_splits_sentences_where_one_chunk_asks_for_them(release, replay, monkeypatch,
                                                                                  chunk):
    """A complex negative is checked against every sentence of its split and room type: where the
    rows of one episode alone read them, the other chunks' sentences come from a scan."""
    from qagen.corpus.priors import Priors
    from qagen.release import rederive as rederive_module
    from qagen.release.rowcheck import Report
    from qagen.release.stats import read_split

    monkeypatch.setattr(rederive_module, "CHUNK", chunk)
    m = orjson.loads((release / "manifest.json").read_bytes())
    cols = [*rederive_module.COLUMNS, "evidence_states"]
    t = pa.concat_tables(read_split(release, s, cols, m) for s in ("train", "valid_seen", "valid_unseen"))
    q, a = t.column("qtype"), t.column("answer")
    complex_no = pc.and_(pc.equal(q, "complex_action_yes_no"), pc.equal(a, "no"))
    first = pc.filter(t.column("episode_id"), complex_no)[0]
    t = t.filter(pc.invert(pc.and_(complex_no, pc.not_equal(t.column("episode_id"), first))))
    assert 0 < pc.sum(pc.equal(t.column("qtype"), "complex_action_yes_no")).as_py()
    report = Report("r")
    priors = Priors.load(release / "priors.json")
    rederive_module.rederive(t, m, report, replay=replay, priors=priors, workers=2)
    assert report.problems == [] and report.checked["rederived_rows"] == t.num_rows
