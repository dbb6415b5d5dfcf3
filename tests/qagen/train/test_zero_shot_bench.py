"""benchmarks/zero_shot.py end to end on the synthetic corpus: arms, report, resume."""

from __future__ import annotations

import pytest

from qagen.plumbing.fileio import read_json

from ...extras import need
from ...scripts import load_script

pytestmark = pytest.mark.train



def _bench():
    return load_script("benchmarks/zero_shot.py", "zero_shot_bench")


def test_arms_report_and_rerun(corpus, tmp_path):
    need("train")
    release, replay = corpus
    bench = _bench()
    argv = [
        "--release", str(release), "--replay", str(replay), "--out", str(tmp_path / "zs"),
        "--holdout-file", str(release / "holdout.json"), "--seeds", "0",
        "--arms", "keep,drop,temporal,reference",
        "--max-episodes", "8", "--epochs", "1", "--eval-other", "1",
    ]  # fmt: skip
    assert bench.main(argv) == 0
    rep = read_json(tmp_path / "zs/report.json")
    runs = rep["seeds"]["0"]["runs"]
    assert set(runs) == {"keep", "drop", "temporal", "reference"}
    assert all(r["zero_shot"]["trained_qa_of_held_out"] == a and r["arm"] == a for a, r in runs.items())
    assert runs["reference"]["holdout_train_episodes"] is None and runs["keep"]["holdout_train_episodes"] == 1
    # drop trains on fewer rows than keep (the held-out episode's questions go too), temporal in between
    n = {a: runs[a]["examples_per_epoch"] for a in runs}
    assert n["drop"] < n["temporal"] < n["keep"] < n["reference"]
    for r in runs.values():
        held = r["zero_shot"]["seen"]["held_out"]
        assert held["n"] == 2 and "rougeL" in held and "n" in held["held_out_recall"]
        assert any("--holdout-file" in c for c in r["commands"])
    assert "--holdout-qa drop" in runs["drop"]["commands"][0]
    assert "--holdout-set" not in runs["reference"]["commands"][0]
    d = rep["seeds"]["0"]["recall_deltas"]
    assert set(d) == {"keep-drop", "temporal-drop", "nontemporal-drop", "temporal-nontemporal",
                      "reference-keep"}
    assert d["nontemporal-drop"] == {"seen": None, "unseen": None}  # arm not run
    md = (tmp_path / "zs/report.md").read_text()
    assert "| keep |" in md and "| reference |" in md and "qagen train" in md
    # a second invocation reuses the finished runs instead of training again
    stamp = (tmp_path / "zs/seed0/keep/bench.json").stat().st_mtime_ns
    assert bench.main(argv) == 0
    assert (tmp_path / "zs/seed0/keep/bench.json").stat().st_mtime_ns == stamp
    assert read_json(tmp_path / "zs/report.json")["seeds"]["0"]["runs"] == runs
    # --report-only trains nothing (an arm never run is left out) and adds the over-seeds summary
    assert bench.main([*argv[:-8], "--arms", "keep,drop,nontemporal", "--report-only"]) == 0
    assert not (tmp_path / "zs/seed0/nontemporal").exists()
    rep = read_json(tmp_path / "zs/report.json")
    summ = rep["summary"]
    assert set(summ["arms"]) == {"keep", "drop"} and summ["seeds"] == [0]
    rec = runs["keep"]["zero_shot"]["seen"]["held_out"]["held_out_recall"]
    cell = summ["arms"]["keep"]["seen"]["recall"]
    assert cell is None if "recall" not in rec else cell == {
        "mean": round(100 * rec["recall"], 1), "sd": None, "n": 1,
        "min": round(100 * rec["recall"], 1), "max": round(100 * rec["recall"], 1)}
    assert "Mean ± sd" in (tmp_path / "zs/report.md").read_text()


def test_summary_is_mean_and_sample_sd_over_seeds():
    bench = _bench()

    def run(recall, rouge, temporal):
        held = {"held_out_recall": {"recall": recall, "n": 10}, "rougeL": rouge, "bleu": 20.0,
                "qa": {"temporal": {"accuracy": temporal}}, "n": 4}
        return {"zero_shot": {"seen": {"held_out": held}, "unseen": {"held_out": {**held, "qa": {}}}}}

    by_seed = {
        0: {"keep": run(0.9, 0.4, 0.5), "drop": run(0.0, 0.5, 0.2)},
        1: {"keep": run(0.1, 0.3, 0.3), "drop": run(0.0, 0.4, 0.2)},
        2: {"keep": run(0.5, 0.5, 0.4)},
    }
    s = bench.summarize(by_seed)
    keep = s["arms"]["keep"]["seen"]
    assert keep["recall"] == {"mean": 50.0, "sd": 40.0, "n": 3, "min": 10.0, "max": 90.0}
    assert keep["BLEU"]["mean"] == 20.0 and keep["BLEU"]["sd"] == 0.0
    assert s["arms"]["keep"]["unseen"]["temporal"] is None  # no temporal accuracy in those runs
    assert s["arms"]["drop"]["seen"]["recall"]["n"] == 2
    # keep − drop exists for seeds 0 and 1 only: 90 and 10 points
    assert s["deltas"]["keep-drop"]["seen"] == {"mean": 50.0, "sd": 56.6, "n": 2, "min": 10.0, "max": 90.0}
    assert s["deltas"]["temporal-drop"]["seen"] is None
    md = "\n".join(bench.summary_table(s))
    assert "| keep | 3 | 50.0 ± 40.0 (10.0–90.0) |" in md and "keep-drop: 50.0 ± 56.6" in md


def test_the_learning_protocol_reaches_each_arm_and_its_printed_command(corpus, tmp_path):
    """The arms train TrainConfig's defaults (the protocol that learns); the options it derives
    from TrainConfig reach the arm's config.json, and its printed `qagen train` line trains the
    same configuration."""
    need("train")
    import shlex

    from typer.testing import CliRunner

    from qagen.cli import app
    from qagen.plumbing.schema import TEMPORAL_QTYPES

    release, replay = corpus
    out = tmp_path / "zs"
    argv = [
        "--release", str(release), "--replay", str(replay), "--out", str(out),
        "--holdout-file", str(release / "holdout.json"), "--seeds", "0", "--arms", "keep",
        "--max-episodes", "8", "--epochs", "1", "--eval-other", "1",
        "--length-group-batches", "2", "--questions-per-type", "3",
    ]  # fmt: skip
    assert _bench().main(argv) == 0
    cfg = read_json(out / "seed0/keep/config.json")
    assert cfg["features"] == "symbolic_tokens" and cfg["tied_qk_init"] == 1.0 and cfg["match_loss"] > 0
    assert cfg["shuffle_examples"] is True and cfg["length_group_batches"] == 2
    assert cfg["questions_per_type"] == 3 and cfg["questions_per_qtype"] == dict.fromkeys(TEMPORAL_QTYPES, 2)
    assert "symbolic_tokens frames" in (out / "report.md").read_text()
    line = read_json(out / "seed0/keep/bench.json")["commands"][0]
    args = shlex.split(line)[1:]
    again = tmp_path / "again"
    args[args.index("--out") + 1] = str(again)
    r = CliRunner().invoke(app, [*args, "--quiet"])
    assert r.exit_code == 0, r.output
    second = read_json(again / "config.json")
    assert {k: v for k, v in cfg.items() if k not in ("out", "progress")} == {
        k: v for k, v in second.items() if k not in ("out", "progress")}
