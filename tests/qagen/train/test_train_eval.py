"""End to end on the synthetic corpus: train, eval (Parquet predictions, Table-1 report), CLI."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import subprocess
import sys

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qagen.plumbing.schema import TEMPORAL_QTYPES
from qagen.train.evaluate import evaluate
from qagen.train.trainer import train

pytestmark = pytest.mark.train


def test_core_package_imports_without_torch():
    code = ("import sys, qagen, qagen.cli, qagen.plumbing.schema; "
            "assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_train_then_eval(cfg_factory, tmp_path, corpus):
    cfg = cfg_factory(epochs=1, holdout_set=0)
    res = train(cfg)
    assert res["episodes"] == 8 and res["holdout_train_episodes"] == 1 and res["skipped"] == 0
    report = evaluate(cfg.out, tmp_path / "eval", progress=False)
    preds = pq.read_table(tmp_path / "eval/predictions/valid_seen.parquet").to_pylist()
    assert {p["column"] for p in preds} == {"seen"}
    assert {p["episode_id"] for p in preds} == {f"trial_valid_seen_{i:03d}" for i in range(3)}
    assert all(
        p["correct"] == (p["prediction"].lower() == p["answer"].lower())
        for p in preds
        if p["qtype"] == "object_yes_no"
    )
    ood = pq.read_table(tmp_path / "eval/predictions/ood.parquet").to_pylist()
    assert sorted(p["column"] for p in ood) == ["seen"] * 3 + ["unseen"] * 3
    assert all(p["episode_id"].startswith("trial_valid_") for p in ood)  # paired with a real episode
    sc = report["scores"]
    assert sc["seen"]["object_yes_no"]["n"] == 12 and sc["unseen"]["long_summary"]["n"] == 6
    assert "bleu" in sc["seen"]["long_summary"]
    zs = report["zero_shot"]
    assert zs["seen"]["held_out"]["n"] == 2 and zs["seen"]["other"]["n"] == 4
    assert zs["trained_qa_of_held_out"] == "keep"
    md = (tmp_path / "eval/metrics.md").read_text()
    assert "| object_yes_no |" in md and "Zero-shot" in md and "ood_extraordinary" in md


def test_eval_is_deterministic(cfg_factory, tmp_path):
    cfg = cfg_factory(epochs=1)
    train(cfg)
    evaluate(cfg.out, tmp_path / "a", splits=("valid_unseen",), progress=False)
    evaluate(cfg.out, tmp_path / "b", splits=("valid_unseen",), progress=False)
    a = (tmp_path / "a/predictions/valid_unseen.parquet").read_bytes()
    assert a == (tmp_path / "b/predictions/valid_unseen.parquet").read_bytes()


def test_blind_trains_on_identical_frames(cfg_factory, tmp_path):
    cfg = cfg_factory(features="blind")
    train(cfg)
    report = evaluate(cfg.out, tmp_path / "e", splits=("valid_seen",), progress=False)
    assert report["features"] == "blind" and report["scores"]["seen"]["object_yes_no"]["n"] == 12


def test_cli_train_and_eval(corpus, tmp_path):
    from qagen.cli import app

    release, replay = corpus
    run = CliRunner().invoke(
        app,
        [
            "train",
            "--release",
            str(release),
            "--replay",
            str(replay),
            "--out",
            str(tmp_path / "r"),
            "--epochs",
            "1",
            "--max-episodes",
            "4",
            "--threads",
            "1",
        ],
    )
    assert run.exit_code == 0, run.output
    assert "trained 4 episodes" in run.output
    ev = CliRunner().invoke(
        app,
        [
            "eval",
            str(tmp_path / "r"),
            "--out",
            str(tmp_path / "e"),
            "--splits",
            "valid_seen",
            "--qtypes",
            "object_yes_no",
        ],
    )
    assert ev.exit_code == 0, ev.output
    assert "| object_yes_no |" in ev.output and (tmp_path / "e/metrics.json").exists()


def test_cli_clean_errors(corpus, tmp_path):
    from qagen.cli import app

    release, _ = corpus
    r = CliRunner().invoke(app, ["train", "--release", str(release), "--out", str(tmp_path / "r")])
    assert r.exit_code == 1 and "symbolic_tokens features need the replay tables" in r.output
    assert r.output.startswith("qagen: error: ") and len(r.output.strip().splitlines()) == 1
    r = CliRunner().invoke(app, ["train", "--release", str(tmp_path / "none"), "--out", str(tmp_path / "r")])
    assert r.exit_code == 1 and "none/manifest.json: not found (is " in r.output
    r = CliRunner().invoke(app, ["eval", str(tmp_path / "none"), "--out", str(tmp_path / "e")])
    assert r.exit_code == 1 and "no checkpoint" in r.output


def test_train_qtypes_restricts_the_examples(cfg_factory):
    from qagen.train.config import TrainConfig

    res = train(cfg_factory(train_qtypes=("object_yes_no",), questions_per_type=10))
    assert res["examples_per_epoch"] == 8 * 4  # 8 train episodes, 4 object_yes_no rows each, no summaries
    with pytest.raises(ValueError, match="train_qtypes"):
        cfg_factory(train_qtypes=("nope",))
    assert TrainConfig.from_dict(cfg_factory(train_qtypes=("object_yes_no",)).to_dict()).train_qtypes == (
        "object_yes_no",
    )


def test_zero_shot_arm_with_a_holdout_file_elsewhere(cfg_factory, corpus, tmp_path):
    """A temporal-only arm trained with its own holdout file; eval scores every held-out episode
    beside the sample and reports recall of the held-out types in the long summaries."""
    from qagen.plumbing.fileio import read_json, write_json

    release, _ = corpus
    h = read_json(release / "holdout.json")
    h["sets"][0]["id"] = 5  # not in <release>/holdout.json: the run must read the file given
    h["type_words"] = {"Apple": ["apple"], "Mug": ["mug"]}
    write_json(tmp_path / "holdout.json", h)
    cfg = cfg_factory(holdout_set=5, holdout_qa="temporal", holdout_file=str(tmp_path / "holdout.json"))
    res = train(cfg)
    assert res["holdout_train_episodes"] == 1
    report = evaluate(cfg.out, tmp_path / "e", splits=("valid_seen",), max_episodes=1, with_held_out=True,
                      progress=False)
    preds = pq.read_table(tmp_path / "e/predictions/valid_seen.parquet").to_pylist()
    held = set(h["sets"][0]["episodes"]["valid_seen"])
    assert held <= {p["episode_id"] for p in preds}
    zs = report["zero_shot"]
    assert zs["set"] == 5 and zs["trained_qa_of_held_out"] == "temporal"
    assert zs["held_qa_qtypes"] == sorted(TEMPORAL_QTYPES)
    ls = [p for p in preds if p["qtype"] == "long_summary" and p["episode_id"] in held]
    m = zs["seen"]["held_out"]
    assert m["n"] == len(ls) == 2 and "rougeL" in m and "bleu" in m
    want = [p for p in ls if "apple" in p["answer"].lower()]
    assert m["held_out_recall"]["n"] == len(want)
    assert m["held_out_recall"]["hits"] == sum("apple" in p["prediction"].lower() for p in want)
    assert m["other_types_recall"]["n"] == sum("mug" in p["answer"].lower() for p in ls)
    assert set(m["qa"]) == {p["category"] for p in preds if p["episode_id"] in held} - {"summary"}
    assert "held-out recall" in (tmp_path / "e/metrics.md").read_text()
    # the reference arm: no holdout in training, scored on the same set
    ref = cfg_factory(out=str(tmp_path / "ref"), holdout_file=str(tmp_path / "holdout.json"))
    train(ref)
    rep = evaluate(ref.out, tmp_path / "re", splits=("valid_seen",), holdout_set=5, progress=False)
    assert rep["zero_shot"]["trained_qa_of_held_out"] == "reference"
    with pytest.raises(ValueError, match="with_held_out needs a holdout set"):
        evaluate(ref.out, tmp_path / "x", with_held_out=True, progress=False)


def test_cli_zero_shot_options(corpus, tmp_path):
    from qagen.cli import app

    release, replay = corpus
    run = CliRunner().invoke(
        app,
        ["train", "--release", str(release), "--replay", str(replay), "--out", str(tmp_path / "r"),
         "--epochs", "1", "--threads", "1", "--holdout-set", "0", "--holdout-qa", "nontemporal",
         "--holdout-file", str(release / "holdout.json")],
    )  # fmt: skip
    assert run.exit_code == 0, run.output
    ev = CliRunner().invoke(
        app,
        ["eval", str(tmp_path / "r"), "--out", str(tmp_path / "e"), "--splits", "valid_seen",
         "--max-episodes", "1", "--with-held-out", "--qtypes", "long_summary"],
    )  # fmt: skip
    assert ev.exit_code == 0, ev.output
    assert "held-out train episodes: nontemporal" in ev.output and "held-out recall" in ev.output
    bad = CliRunner().invoke(
        app,
        ["train", "--release", str(release), "--replay", str(replay), "--out", str(tmp_path / "b"),
         "--holdout-set", "0", "--holdout-qa", "some"],
    )  # fmt: skip
    # a setting that does not hold is a usage error (exit 2), one line naming the setting
    assert bad.exit_code == 2 and "holdout_qa" in bad.output and "nontemporal" in bad.output


def test_cli_takes_the_benchmark_protocol(corpus, tmp_path):
    """Every option of the benchmark's protocol reaches the run's config.json from the CLI."""
    import json

    from qagen.cli import app

    release, replay = corpus
    out = tmp_path / "r"
    r = CliRunner().invoke(app, [
        "train", "--release", str(release), "--replay", str(replay), "--out", str(out), "--quiet",
        "--features", "symbolic_tokens", "--model", "tiny", "--epochs", "1", "--batch-size", "16",
        "--questions-per-qtype", "simple_just_before=2,complex_just_after=0", "--shuffle-examples",
        "--length-group-batches", "4", "--warmup-steps", "3", "--tied-qk-init", "1.0"])
    assert r.exit_code == 0, r.output
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["questions_per_qtype"] == {"simple_just_before": 2, "complex_just_after": 0}
    keys = ("shuffle_examples", "length_group_batches", "warmup_steps", "tied_qk_init")
    assert [cfg[k] for k in keys] == [True, 4, 3, 1.0]
    r = CliRunner().invoke(app, ["train", "--release", str(release), "--out", str(out),
                                 "--questions-per-qtype", "simple_just_before"])
    assert r.exit_code == 2 and "expected qtype=N" in r.output


def test_score_of_the_runs_predictions_is_evals_report(cfg_factory, corpus, tmp_path):
    """`qagen eval` is `qagen score` over the run's predictions: handed in as one file, the
    run's predictions give exactly eval's numbers (Tables 1, 2 and 4, coverage)."""
    import json

    import pandas as pd

    from qagen.cli import app

    release, _ = corpus
    cfg = cfg_factory(epochs=1)
    train(cfg)
    evaluate(cfg.out, tmp_path / "eval", max_episodes=2, progress=False)
    metrics = json.loads((tmp_path / "eval/metrics.json").read_text())
    parts = sorted((tmp_path / "eval/predictions").glob("*.parquet"))
    preds = pd.concat([pd.read_parquet(p) for p in parts])[["question_id", "prediction", "column"]]
    preds.sample(frac=1.0, random_state=0).to_json(tmp_path / "preds.jsonl", orient="records", lines=True)
    r = CliRunner().invoke(app, ["score", str(tmp_path / "preds.jsonl"), "--release", str(release), "--json"])
    assert r.exit_code == 3, r.output  # a sample of 2 episodes a split: the rest is missing
    assert r.stderr.startswith("missing: ")
    got = json.loads(r.stdout)
    for key in ("scores", "ood", "error_overlap", "coverage"):
        assert got[key] == metrics[key], key
    assert metrics["coverage"]["valid_seen"]["scored"] < metrics["coverage"]["valid_seen"]["expected"]
    assert metrics["error_overlap"]["seen"]["object_yes_no"]["missed"] + \
        metrics["error_overlap"]["seen"]["object_yes_no"]["answered"] > 0
    assert "Error overlap (Table 2)" in (tmp_path / "eval/metrics.md").read_text()
