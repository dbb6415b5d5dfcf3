"""croissant.json of a release built in this code's layout (question rows, annotations, episodes,
and the same in extended/): mlcroissant validates it with no warning, every config of the card is a
record set whose rows it reads, and its name, url and date are the release's own."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from qagen.plumbing.fileio import read_json
from qagen.release.card_tables import hf_configs
from qagen.release.croissant import CROISSANT_FILE, croissant, write_croissant
from qagen.release.stats import read_manifest

from ..qa_synth import write_replay

mlc = pytest.importorskip("mlcroissant")


@pytest.fixture(scope="module")
def staged(tmp_path_factory) -> Path:
    """A release as ``make release`` stages it (``v7.tmp``), with the extended config inside."""
    from qagen.corpus.build import build
    from qagen.corpus.extended.build import build_extended

    replay = write_replay(tmp_path_factory.mktemp("replay"))
    out = tmp_path_factory.mktemp("rel") / "v7.tmp"
    build(replay, out, alfred=False, progress=False)
    build_extended(replay, out, priors=out / "priors.json")
    return out


def _issues(path: Path, caplog) -> tuple[set[str], list[str]]:
    """mlcroissant's warnings on the metadata (its own record, and what it logs)."""
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        ds = mlc.Dataset(jsonld=str(path))  # raises on an error
    logged = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    return set(ds.metadata.ctx.issues.warnings), logged


def test_mlcroissant_validates_it_with_no_warning_and_reads_every_config(staged, caplog, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1798200000")  # 2026-12-25, noon UTC
    meta = read_json(write_croissant(staged))
    assert meta["name"] == "qagen-alfred-v7"  # not the staging folder's name
    assert meta["url"] == "./" and meta["datePublished"] == "2026-12-25"
    warnings, logged = _issues(staged / CROISSANT_FILE, caplog)
    assert warnings == set() and logged == []
    manifest = read_manifest(staged)
    configs = dict(hf_configs(staged, manifest))
    names = ["questions" if n == "default" else n for n in configs]
    assert [r["name"] for r in meta["recordSet"]] == names
    assert {"annotations", "episodes", "extended", "extended_annotations", "extended_episodes"} <= set(names)
    ds = mlc.Dataset(jsonld=str(staged / CROISSANT_FILE))
    sub = read_manifest(staged / "extended")
    rows = {"questions": manifest["shards"], "annotations": manifest["annotation_shards"],
            "episodes": manifest["episode_shards"], "extended": sub["shards"],
            "extended_annotations": sub["annotation_shards"], "extended_episodes": sub["episode_shards"]}
    for name, shards in rows.items():
        assert sum(1 for _ in ds.records(name)) == sum(s["rows"] for s in shards), name
    # every shard of every config is a file with its sha256, and no file is two configs'
    files = {d["@id"]: d.get("sha256") for d in meta["distribution"] if d["@type"] == "cr:FileObject"}
    for prefix, m in (("", manifest), ("extended/", sub)):
        for key in ("shards", "annotation_shards", "episode_shards"):
            assert all(files[prefix + s["path"]] == s["sha256"] for s in m[key]), (prefix, key)
    # the default question rows hold no analysis column; the annotations are keyed by question_id
    fields = {r["name"]: [f["name"] for f in r["field"]] for r in meta["recordSet"]}
    assert "evidence_states" not in fields["questions"] and "evidence_states" in fields["annotations"]
    assert meta["recordSet"][1]["key"] == {"@id": "annotations/question_id"}


def test_the_date_stays_when_the_metadata_is_written_again(staged, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1798200000")
    write_croissant(staged)
    monkeypatch.delenv("SOURCE_DATE_EPOCH")
    assert croissant(staged)["datePublished"] == "2026-12-25"
    (staged / CROISSANT_FILE).unlink()
    import datetime as dt

    assert croissant(staged)["datePublished"] == dt.datetime.now(dt.UTC).date().isoformat()


def test_the_old_metadata_warned(staged, caplog, tmp_path):
    """What the metadata of releases/v6 lacked, mlcroissant says: without the date, and with the
    shorter context, the same document warns (so the no-warning test above can fail)."""
    meta = croissant(staged)
    del meta["datePublished"]
    for k in ("samplingRate", "equivalentProperty"):
        del meta["@context"][k]
    path = staged / "old.json"
    path.write_text(json.dumps(meta))
    try:
        warnings, logged = _issues(path, caplog)
    finally:
        path.unlink()
    assert any("datePublished" in w for w in warnings)
    assert any("not standard" in m for m in logged)
