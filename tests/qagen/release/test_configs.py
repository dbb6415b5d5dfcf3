"""A release that carries the extended config (releases/v6's shape): the nine types' folder with
``extended/`` inside it, named in its manifest. Built from the hand-made replay: validate checks the
config as a release and re-derives its answers, catches a corrupted extended row (a flipped answer,
a dropped evidence state) that only the re-derivation can see, and a changed config manifest; the
SHA256SUMS above a release reaches its config folder; the readers open the folder as a release
(how ``qagen score`` grades its rows: tests/qagen/evaluate/test_score_configs.py)."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from qagen.cli import app
from qagen.plumbing.fileio import read_json, write_json
from qagen.plumbing.releases import named_configs, record_sums, release_dirs
from qagen.release.validate import validate

from ..shard_edit import edit_rows, reseal

ROOT = Path(__file__).parents[3]
RELEASES = release_dirs(ROOT / "releases")
NEWEST_CARRIES = bool(RELEASES) and "extended" in named_configs(read_json(RELEASES[-1] / "manifest.json"))


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _copy(release: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "r"
    shutil.copytree(release, dst)
    return dst


def _rewrite(release: Path, split: str, edit) -> list[str]:
    """Apply ``edit`` to the rows of the extended shard of ``split`` and re-seal it as a careful
    tamperer would: the shards' sha256 in the config's manifest, and that manifest's sha256 in
    the release's. Returns the question ids ``edit`` reports changed."""
    folder = release / "extended"
    changed = edit_rows(folder, edit, f"{split}/part-00000.parquet")
    reseal(folder)
    return changed


def test_the_release_names_its_config_and_validates_it_as_a_release(v6):
    replay, release = v6
    configs = named_configs(read_json(release / "manifest.json"))
    assert configs == {"extended": {"path": "extended/manifest.json",
                                    "sha256": _sha(release / "extended" / "manifest.json")}}
    sub = read_json(release / "extended" / "manifest.json")
    assert sub["config"] == "extended"
    report = validate(release, replay=replay)
    assert report.ok, report.text()
    rows = sum(s["rows"] for s in sub["shards"])
    assert rows > 0 and report.checked["extended"]["rows"] == rows
    assert report.checked["extended"]["rederived_rows"] == rows  # every extended answer re-derived
    assert report.checked["rederived_rows"] == report.checked["rows"] - read_json(
        release / "manifest.json")["splits"]["ood"]["rows"]


def test_a_corrupted_extended_row_fails_validation(v6, tmp_path):
    """Answers swapped between a yes and a no of one type (the balance the manifest records still
    holds): what the release's own files cannot tell, the re-derivation from the replay does, in
    the config's rows. One evidence state dropped the files tell on their own: the type's record
    names its evidence rule, which validate holds the rows to against the episodes config."""
    replay, release = v6
    bad = _copy(release, tmp_path)

    def swap(rows):
        yes = next(r for r in rows if r["qtype"] == "seen_by" and r["answer"] == "yes")
        no = next(r for r in rows if r["qtype"] == "seen_by" and r["answer"] == "no")
        yes["answer"], no["answer"] = "no", "yes"
        yes["evidence_states"] = []  # as a "no" would have: nothing in the files gives it away
        return [yes["question_id"], no["question_id"]]

    flipped_yes, flipped_no = _rewrite(bad, "valid_seen", swap)
    assert validate(bad).ok, validate(bad).text()  # sealed: the files agree with each other
    report = validate(bad, replay=replay)
    assert not report.ok
    assert any(p.startswith(f"extended: {flipped_yes}: ") for p in report.problems), report.text()
    assert any(p.startswith(f"extended: {flipped_no}: ") for p in report.problems), report.text()
    assert report.n_problems == 2, report.text()
    # the folder on its own fails the same way, and so does the command line
    alone = validate(bad / "extended", replay=replay)
    assert alone.n_problems == 2 and all(not p.startswith("extended: ") for p in alone.problems)
    r = CliRunner().invoke(app, ["validate", str(bad), "--replay", str(replay)])
    assert r.exit_code == 1 and flipped_yes in r.output

    dropped_copy = _copy(release, tmp_path / "dropped")

    def drop(rows):
        r = next(r for r in rows if r["qtype"] == "seen_by" and r["answer"] == "yes"
                 and len(r["evidence_states"]) > 1)
        r["evidence_states"] = r["evidence_states"][:-1]
        return [r["question_id"]]

    (dropped,) = _rewrite(dropped_copy, "valid_seen", drop)
    files = validate(dropped_copy)
    ext = [p for p in files.problems if p.startswith("extended: ")]
    assert len(ext) == 1 and ext[0].startswith(f"extended: {dropped}: evidence_states are not the states "
                                               "before plan step"), files.text()


def test_the_release_and_its_config_are_rederived_in_one_pass_reporting_as_apart(v6, tmp_path, monkeypatch):
    """A replay that lost an episode since the build (its scenes row quarantined): one validate
    re-derives both folders in one pass over the episodes, each chunk loaded once for both, and
    reports what validating each folder on its own reports, the release's problems first, the
    config's after, prefixed by its name."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    from qagen.corpus.load import SplitTables
    from qagen.release import rederive, rowcheck

    replay, release = v6
    lost = tmp_path / "replay"
    shutil.copytree(replay, lost)
    scenes = pq.read_table(lost / "scenes" / "valid_seen.parquet")
    eid = scenes.column("episode_id")[0].as_py()
    at = pc.equal(scenes.column("episode_id"), eid)
    for col, value in (("status", "quarantined"), ("reason", "lost since the build")):
        i = scenes.schema.get_field_index(col)
        scenes = scenes.set_column(i, col, pc.if_else(at, pa.scalar(value), scenes.column(col)))
    pq.write_table(scenes, lost / "scenes" / "valid_seen.parquet")
    loads: list[tuple[str, str]] = []
    real = SplitTables.load

    def counted(self, *a, **k):
        loads.append((self.split, self.episodes.column("episode_id")[0].as_py()))
        return real(self, *a, **k)

    monkeypatch.setattr(SplitTables, "load", counted)
    monkeypatch.setattr(rowcheck, "MAX_LISTED", 10**6)  # every problem listed, the config's too
    report = validate(release, replay=lost, workers=1)  # in this process: every load counted
    chunks = [it for s in ("train", "valid_seen", "valid_unseen") for it in rederive._split(lost, s)["items"]]
    assert len(loads) == len(set(loads)) == len(chunks)  # each chunk once, for both folders
    alone = validate(release / "extended", replay=lost, workers=1)
    ours = [p for p in report.problems if not p.startswith("extended: ")]
    assert report.problems == ours + [f"extended: {p}" for p in alone.problems]  # the release's first
    assert ours and alone.problems and report.n_problems == len(report.problems)
    trial = eid.rsplit("/", 1)[-1]
    for problems in (ours, alone.problems):  # its rows, and (the release's) negatives it wrote
        assert any(p.startswith(f"{trial}/") and p.endswith("not usable in the sources") for p in problems)
    assert report.checked["extended"] == alone.checked


def test_a_changed_config_manifest_fails_validation(v6, tmp_path):
    _, release = v6
    bad = _copy(release, tmp_path)
    m = read_json(bad / "extended" / "manifest.json")
    m["seed"] = 7
    write_json(bad / "extended" / "manifest.json", m)
    report = validate(bad)
    assert any("extended/manifest.json: sha256 differs" in p for p in report.problems), report.text()
    (bad / "extended" / "manifest.json").unlink()
    assert any("configs/extended" in p and "missing" in p for p in validate(bad).problems)


def test_the_sums_above_a_release_reach_its_config_folder(v6, tmp_path):
    _, release = v6
    releases = tmp_path / "releases"
    made = _copy(release, releases)
    made = made.rename(releases / "v9")
    record_sums(made)
    assert validate(made).ok and validate(made / "extended").ok
    assert validate(made / "extended").checked["files_as_recorded"] > 0
    (made / "extended" / "priors.json").write_bytes((made / "extended" / "priors.json").read_bytes() + b" ")
    for folder in (made, made / "extended"):
        report = validate(folder)
        assert any("v9/extended/priors.json: sha256 differs" in p for p in report.problems), report.text()


def test_the_readers_open_the_config_folder_as_a_release(v6):
    from qagen.corpus.extended import NAMES
    from qagen.release.stats import counts, read_split

    _, release = v6
    folder = release / "extended"
    t = read_split(folder, "valid_seen", ["qtype", "answer"])
    assert t.num_rows and set(t.column("qtype").to_pylist()) <= set(NAMES)
    got = counts(folder)
    m = read_json(folder / "manifest.json")
    assert {s: sum(c.values()) for s, c in got.items()} == {s: v["rows"] for s, v in m["splits"].items()}


def test_croissant_describes_the_config_rows_and_mlcroissant_reads_them(v6, tmp_path):
    mlc = pytest.importorskip("mlcroissant")
    from qagen.corpus.extended import NAMES
    from qagen.release.croissant import write_croissant

    _, release = v6
    copy = _copy(release, tmp_path)
    meta = read_json(write_croissant(copy))
    names = ["questions", "annotations", "episodes", "extended", "extended_annotations", "extended_episodes"]
    if not read_json(copy / "manifest.json").get("annotation_shards"):  # before generator 7
        names = [n for n in names if not n.endswith("annotations")]
    assert [r["name"] for r in meta["recordSet"]] == names
    ds = mlc.Dataset(jsonld=str(copy / "croissant.json"))
    rows = [r["extended/qtype"].decode() for r in ds.records("extended")]
    sub = read_json(copy / "extended" / "manifest.json")
    assert len(rows) == sum(s["rows"] for s in sub["shards"]) and set(rows) <= set(NAMES)
    files = {d["name"]: d.get("sha256") for d in meta["distribution"]}
    for s in sub["shards"]:
        assert files[f"extended/{s['path']}"] == s["sha256"]
    if NEWEST_CARRIES:  # the committed release's metadata too, with the first of its extended rows
        newest = mlc.Dataset(jsonld=str(RELEASES[-1] / "croissant.json"))
        assert next(iter(newest.records("extended")))["extended/qtype"].decode() in NAMES
