"""A release that carries the extended config (releases/v6's shape): the nine types' folder with
``extended/`` inside it, named in its manifest. Built from the hand-made replay: validate checks the
config as a release and re-derives its answers, catches a corrupted extended row (a flipped answer,
a dropped evidence state) that only the re-derivation can see, and a changed config manifest; the
SHA256SUMS above a release reaches its config folder; the readers open the folder as a release;
``qagen score`` grades predictions of its rows per type."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import orjson
import pytest
from typer.testing import CliRunner

from qagen.cli import app
from qagen.corpus.build import build
from qagen.corpus.extended.build import build_extended
from qagen.plumbing.fileio import read_json, write_json
from qagen.plumbing.releases import named_configs, record_sums, release_dirs
from qagen.release.validate import validate

from ..qa_synth import write_replay
from ..shard_edit import edit_rows, reseal, split_table

ROOT = Path(__file__).parents[3]
RELEASES = release_dirs(ROOT / "releases")
NEWEST_CARRIES = bool(RELEASES) and "extended" in named_configs(read_json(RELEASES[-1] / "manifest.json"))


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def v6(tmp_path_factory):
    """(replay, release): the nine types, then the extended config into the same folder."""
    replay = write_replay(tmp_path_factory.mktemp("replay"))
    out = tmp_path_factory.mktemp("v6") / "r"
    build(replay, out, alfred=False, progress=False)
    build_extended(replay, out, priors=out / "priors.json")
    return replay, out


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


WRONG = {"yes": "no", "no": "yes", "0": "1", "1": "2", "2": "3", "3": "0"}


def _predictions(rows, wrong_every: int):
    """One prediction per row: the answer, but every ``wrong_every``-th row of each type wrong."""
    seen, preds, right = {}, [], {}
    for r in rows:
        k = seen[r["qtype"]] = seen.get(r["qtype"], -1) + 1
        ok = k % wrong_every != 0
        pred = r["answer"] if ok else (r["choices"][1] if r["choices"] and r["answer"] == r["choices"][0]
                                       else r["choices"][0] if r["choices"]
                                       else WRONG.get(r["answer"], "a spoon" if r["answer"] != "a spoon"
                                                      else "a fork"))
        right.setdefault(r["qtype"], []).append(ok)
        preds.append({"question_id": r["question_id"], "prediction": pred})
    return preds, {q: sum(v) / len(v) for q, v in right.items()}


def _score_cli(folder: Path, rows, tmp_path: Path) -> tuple[dict, dict]:
    preds, want = _predictions(rows, 3)
    path = tmp_path / "preds.jsonl"
    path.write_bytes(b"".join(orjson.dumps(p) + b"\n" for p in preds))
    args = ["score", str(path), "--release", str(folder), "--splits", "valid_seen", "--json"]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    return orjson.loads(r.stdout), want


def test_score_grades_predictions_of_the_config_rows_per_type(v6, tmp_path):
    _, release = v6
    folder = release / "extended"
    rows = split_table(folder, "valid_seen").to_pylist()
    report, want = _score_cli(folder, rows, tmp_path)
    got = report["scores"]["seen"]
    assert {q: got[q]["accuracy"] for q in want} == pytest.approx(want)
    assert {q: got[q]["n"] for q in want} == {q: sum(r["qtype"] == q for r in rows) for q in want}
    assert report["problems"]["missing"] == report["problems"]["unknown"] == 0
    assert "category:temporal" in got  # the types' records are known while the folder is scored




@pytest.mark.skipif(not NEWEST_CARRIES, reason="the newest release carries no extended config")
def test_score_grades_every_extended_type_of_the_newest_release(tmp_path):
    """count (exact 0-3) and take_out (an object, exact) too, which the hand-made replay never asks."""
    folder = RELEASES[-1] / "extended"
    rows = split_table(folder, "valid_seen").to_pylist()
    report, want = _score_cli(folder, rows, tmp_path)
    got = report["scores"]["seen"]
    assert set(want) == {"order_yes_no", "order_either_or", "count", "object_state_yes_no", "take_out",
                         "seen_by"}
    assert {q: got[q]["accuracy"] for q in want} == pytest.approx(want)
    assert set(report["baselines"]["seen"]) == set(want)  # the config's own audit.json


def test_score_on_the_release_takes_the_rows_of_the_configs_it_carries(v6, tmp_path):
    """--release <release>: extended predictions are scored beside the nine types' when given, and
    not expected when none is."""
    from qagen.release.score import score

    _, release = v6
    nine = split_table(release, "valid_seen").to_pylist()
    extended = split_table(release / "extended", "valid_seen").to_pylist()
    preds, right = _predictions(nine, 10**9)  # every nine-type answer right but each type's first
    alone = score(release, preds, splits=["valid_seen"])
    assert alone["problems"]["missing"] == 0 and alone["coverage"]["valid_seen"]["expected"] == len(nine)
    assert not {r["qtype"] for r in extended} & set(alone["scores"]["seen"])
    more, want = _predictions(extended, 3)
    both = score(release, preds + more, splits=["valid_seen"])
    assert both["problems"]["missing"] == both["problems"]["unknown"] == 0
    assert both["coverage"]["valid_seen"]["expected"] == len(nine) + len(extended)
    got = both["scores"]["seen"]
    assert {q: got[q]["accuracy"] for q in want} == pytest.approx(want)
    nine_alone = alone["scores"]["seen"]["object_yes_no"]["accuracy"]
    assert got["object_yes_no"]["accuracy"] == pytest.approx(right["object_yes_no"]) == nine_alone
    # half the extended predictions: the rest of the config's rows are missing, not unknown
    part = score(release, preds + more[::2], splits=["valid_seen"])
    assert part["problems"]["missing"] == len(more) - len(more[::2]) and part["problems"]["unknown"] == 0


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
