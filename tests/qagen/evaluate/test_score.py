"""``qagen score`` on a synthetic build: formats, partial / duplicate / unknown ids, exit codes,
subsets, Table 2 and the audit baselines."""

from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest
from typer.testing import CliRunner

from qagen.cli import app
from qagen.evaluate.score import (
    baselines,
    error_overlap,
    present_objects,
    read_predictions,
    score,
    score_file,
)
from qagen.plumbing.errors import DataError, UsageError

from ..shard_edit import split_table

pytest.importorskip("rouge_score")
pytest.importorskip("sacrebleu")


@pytest.fixture(scope="module")
def answers(built):
    _, release = built
    df = pd.concat([split_table(release, s).to_pandas() for s in ("valid_seen", "valid_unseen")])
    return df.sort_values("question_id").reset_index(drop=True)


def _preds(df, wrong=()):
    """Predictions equal to the answers, but "wrong" for the qtypes in ``wrong``."""
    return [{"question_id": q, "prediction": "wrong" if t in wrong else a}
            for q, t, a in zip(df["question_id"], df["qtype"], df["answer"], strict=True)]


def test_the_answers_score_every_type_full_and_a_wrong_type_zero(built, answers):
    _, release = built
    rep = score(release, _preds(answers, wrong={"object_yes_no"}))
    assert rep["splits"] == ["valid_seen", "valid_unseen"]
    assert rep["problems"]["missing"] == rep["problems"]["duplicate"] == rep["problems"]["unknown"] == 0
    n = answers.groupby(["split", "qtype"]).size()
    for split, col in (("valid_seen", "seen"), ("valid_unseen", "unseen")):
        for qtype, m in rep["scores"][col].items():
            if qtype.startswith("category:"):
                continue
            assert m["n"] == n[(split, qtype)]
            assert m["accuracy"] == (0.0 if qtype == "object_yes_no" else 1.0)
        assert rep["scores"][col]["long_summary"]["bleu"] == pytest.approx(100.0)
        assert rep["coverage"][split] == {"expected": n[split].sum(), "scored": n[split].sum(), "share": 1.0}


def test_formats_give_the_same_report(built, answers, tmp_path):
    _, release = built
    df = pd.DataFrame(_preds(answers, wrong={"simple_just_after"}))
    df.to_json(tmp_path / "p.jsonl", orient="records", lines=True)
    df.to_csv(tmp_path / "p.csv", index=False)
    df.to_parquet(tmp_path / "p.parquet")
    reps = [score_file(tmp_path / f"p.{ext}", release) for ext in ("jsonl", "csv", "parquet")]
    for r in reps:
        r.pop("predictions")
    assert reps[0] == reps[1] == reps[2]
    assert reps[0]["scores"]["seen"]["simple_just_after"]["accuracy"] == 0.0


def test_partial_duplicate_and_unknown_each_get_one_line_and_exit_3(built, answers, tmp_path):
    _, release = built
    preds = _preds(answers)
    kept = preds[::2]  # half of every split
    dup = [kept[0] | {"prediction": "surely wrong"}]  # a second answer to the first question
    bad = [{"question_id": "trial_nope/object_yes_no/00", "prediction": "yes"}]
    pd.DataFrame(kept + dup + bad).to_json(tmp_path / "p.jsonl", orient="records", lines=True)
    r = CliRunner().invoke(app, ["score", str(tmp_path / "p.jsonl"), "--release", str(release), "--json",
                                 "--out", str(tmp_path / "out")])
    assert r.exit_code == 3, r.output
    err = [line for line in r.stderr.splitlines() if not line.startswith(("wrote ", "note: "))]
    assert [line.split(":")[0] for line in err] == ["missing", "duplicate", "unknown"]
    assert f"missing: {len(preds) - len(kept):,} of {len(preds):,} questions" in err[0]
    assert f"scored on the {len(kept):,} covered" in err[0]
    assert "trial_nope/object_yes_no/00" in err[2]
    rep = json.loads(r.stdout)
    assert rep == json.loads((tmp_path / "out/score.json").read_text())
    # scored on what it covers: the first prediction of the duplicate, so everything right
    assert all(m["accuracy"] == 1.0 for col in rep["scores"].values() for m in col.values())
    assert sum(c["scored"] for c in rep["coverage"].values()) == len(kept)
    # the same file, complete and clean, carrying its questions: exit 0, nothing on stderr
    full = [p | {"question": q} for p, q in zip(preds, answers["question"], strict=True)]
    pd.DataFrame(full).to_json(tmp_path / "full.jsonl", orient="records", lines=True)
    r = CliRunner().invoke(app, ["score", str(tmp_path / "full.jsonl"), "--release", str(release)])
    assert r.exit_code == 0 and r.stderr == "" and "| object_yes_no | 100.0 (" in r.stdout


def test_splits_declares_what_is_due(built, answers, tmp_path):
    _, release = built
    seen = [p for p, s in zip(_preds(answers), answers["split"], strict=True) if s == "valid_seen"]
    assert score(release, seen)["splits"] == ["valid_seen"]
    rep = score(release, seen, splits=["valid_seen", "valid_unseen"])
    assert rep["coverage"]["valid_unseen"]["scored"] == 0 and rep["problems"]["missing"] > 0
    with pytest.raises(UsageError, match="tests_seen not in"):
        score(release, seen, splits=["tests_seen"])


def test_ood_predictions_are_keyed_by_their_column(built):
    _, release = built
    ood = split_table(release, "ood").to_pandas()
    preds = [{"question_id": q, "prediction": "no", "column": c}
             for q in ood["question_id"] for c in ("seen", "unseen")]
    preds[0]["prediction"] = "yes"
    bad = {"question_id": ood["question_id"][0], "prediction": "no", "column": "train"}
    rep = score(release, [*preds, bad])
    assert rep["problems"]["unknown"] == 1 and rep["problems"]["duplicate"] == 0
    assert rep["coverage"]["ood"] == {"expected": 2 * len(ood), "scored": 2 * len(ood), "share": 1.0}
    first = ood["qtype"][0]
    assert rep["ood"]["seen"][first]["accuracy"] < 1.0 == rep["ood"]["unseen"][first]["accuracy"]
    plain = score(release, [{"question_id": q, "prediction": "no"} for q in ood["question_id"]])
    assert set(plain["ood"]) == {"none"} and plain["problems"]["missing"] == 0


def test_bad_files_name_the_file_and_line(built, tmp_path):
    _, release = built
    (tmp_path / "p.jsonl").write_text('{"question_id": "a", "prediction": "yes"}\n{"question_id": "b"}\n')
    with pytest.raises(DataError, match=r"p.jsonl: line 2: field 'prediction' missing"):
        read_predictions(tmp_path / "p.jsonl")
    (tmp_path / "p.txt").write_text("x")
    r = CliRunner().invoke(app, ["score", str(tmp_path / "p.txt"), "--release", str(release)])
    assert r.exit_code == 2 and "unknown predictions format '.txt'" in r.stderr
    (tmp_path / "q.jsonl").write_text('{"question_id": "nope", "prediction": "yes"}\n')
    r = CliRunner().invoke(app, ["score", str(tmp_path / "q.jsonl"), "--release", str(release)])
    assert r.exit_code == 1 and "no prediction names a question of" in r.stderr


def test_a_subset_is_scored_apart_and_alone(built, answers, tmp_path):
    _, src = built
    release = tmp_path / "rel"
    shutil.copytree(src, release)
    obj = answers[answers["category"] == "object"]["question_id"].tolist()[:7]
    (release / "subsets").mkdir()
    (release / "subsets" / "hard.txt").write_text("\n".join(obj) + "\n")
    preds = _preds(answers)
    preds = [p | {"prediction": "wrong"} if p["question_id"] == obj[0] else p for p in preds]
    rep = score(release, preds)
    sub = rep["subsets"]["hard"]
    assert sum(c["expected"] for c in sub["coverage"].values()) == 7
    assert sum(m["n"] for c in sub["scores"].values() for k, m in c.items() if k.startswith("category:")) == 7
    assert sum(m["n"] * m["accuracy"] for c in sub["scores"].values() for k, m in c.items()
               if k.startswith("category:")) == pytest.approx(6)
    alone = score(release, preds, subset="hard")
    assert alone["problems"]["missing"] == 0 and alone["problems"]["outside"] == len(preds) - 7
    assert "subsets" not in alone
    with pytest.raises(UsageError, match="no subset 'easy'.*hard"):
        score(release, preds, subset="easy")


def test_error_overlap_counts_objects_the_summary_misses_too():
    rows = [
        {"column": "seen", "episode_id": "e1", "qtype": "long_summary", "objects": [],
         "answer": "pick up the apple, put the mug in the sink", "prediction": "pick up the apple"},
        # the mug: missed by yes/no and by the summary; the apple: answered, named by the summary
        {"column": "seen", "episode_id": "e1", "qtype": "object_yes_no", "objects": ["Mug"], "answer": "yes",
         "prediction": "no"},
        {"column": "seen", "episode_id": "e1", "qtype": "object_yes_no", "objects": ["Apple"],
         "answer": "yes", "prediction": "yes"},
        # a "no" row names nothing that was there; a type the reference summary omits does not count
        {"column": "seen", "episode_id": "e1", "qtype": "object_yes_no", "objects": ["Pan"], "answer": "no",
         "prediction": "yes"},
        {"column": "seen", "episode_id": "e1", "qtype": "object_yes_no", "objects": ["Sink"], "answer": "yes",
         "prediction": "no"},
        {"column": "seen", "episode_id": "e1", "qtype": "object_either_or", "objects": ["Bowl", "Apple"],
         "answer": "apple", "prediction": "bowl"},
        # an episode without a predicted long summary is left out
        {"column": "seen", "episode_id": "e2", "qtype": "object_yes_no", "objects": ["Mug"], "answer": "yes",
         "prediction": "no"},
    ]
    assert present_objects(rows[5]) == ["Apple"] and present_objects(rows[3]) == []
    out = error_overlap(rows)["seen"]
    assert out["object_yes_no"] == {"missed": 2, "missed_by_summary_too": 2, "answered": 1,
                                    "answered_missed_by_summary": 0, "overlap": 1.0, "base": 0.0}
    assert out["object_either_or"] == {"missed": 1, "missed_by_summary_too": 0, "answered": 0,
                                       "answered_missed_by_summary": 0, "overlap": 0.0}


def test_baselines_are_the_audit_files(tmp_path):
    from qagen.plumbing.fileio import read_json

    audit = read_json("releases/v4/audit.json")
    b = baselines("releases/v4", ["valid_seen", "valid_unseen"])
    cell = audit["qtypes"]["object_yes_no"]["splits"]["valid_seen"]
    assert b["seen"]["object_yes_no"] == {
        "text": cell["best"], "text_baseline": cell["best_baseline"], "room": cell["context"]["room_best"],
        "room_baseline": cell["context"]["room_best_baseline"],
        "scene": cell["context"]["accuracy"]["scene_majority"]}
    assert set(b) == {"seen", "unseen"} and baselines(tmp_path, ["valid_seen"]) == {}
