"""benchmarks/train_symbolic_vs_blind.py end to end on the synthetic corpus: arms, seeds, curves."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import pytest

from qagen.plumbing.fileio import read_json

from ...scripts import load_script

pytestmark = pytest.mark.train


def test_arms_seeds_curves_and_png(corpus, tmp_path):
    release, replay = corpus
    bench = load_script("benchmarks/train_symbolic_vs_blind.py", "symbolic_vs_blind_bench")
    out = tmp_path / "bench"
    argv = [
        "--release", str(release), "--replay", str(replay), "--out", str(out), "--seeds", "0,1",
        "--max-episodes", "8", "--epochs", "2", "--eval-episodes", "3", "--questions-per-type", "1",
        "--questions-per-qtype", "simple_just_before=1,complex_just_before=1,simple_just_after=1,"
        "complex_just_after=1", "--eval-every", "1", "--jobs", "2",
    ]  # fmt: skip
    rc = bench.main(argv)
    assert rc in (0, 1)  # two epochs on 8 episodes learn nothing; the exit code is the margin's
    rep = read_json(out / "report.json")
    assert set(rep["runs"]) == {"0", "1"}
    for seed in ("0", "1"):
        runs = rep["runs"][seed]
        assert set(runs) == {"blind", "scene", "symbolic"}
        assert runs["symbolic"]["features"] == "symbolic_tokens"
        for arm, curve in rep["curves"][seed].items():
            assert [p["epoch"] for p in curve] == [1, 2]
            assert curve[1]["step"] == 2 * curve[0]["step"] == runs[arm]["steps"]
            assert set(curve[0]["scores"]) == {"valid_seen", "valid_unseen"}
        assert set(rep["lead_points"]["symbolic_over_scene"][seed]) == {"valid_seen", "valid_unseen"}
        # the last epoch alone is scored on the temporal types too
        assert "category:temporal" in curve[1]["scores"]["valid_seen"]
        assert "category:temporal" not in curve[0]["scores"]["valid_seen"]
        for arm in ("blind", "scene"):
            for split in ("valid_seen", "valid_unseen"):
                best = rep["place_yes_no_max"][seed][arm][split]
                assert best["qtype"].endswith("_yes_no") and 0 <= best["accuracy"] <= 1
        cfg = read_json(out / f"seed-{seed}" / "symbolic" / "config.json")
        assert cfg["tied_qk_init"] == 1.0 and cfg["shuffle_examples"] is True
        assert cfg["questions_per_qtype"]["complex_just_after"] == 1
        assert (out / f"seed-{seed}" / "log.txt").exists()  # each seed ran in its own worker
    assert rep["passed"] == (rc == 0)
    assert rep["place_yes_no_ok"] in (True, False)
    assert "Temporal types at the last epoch" in (out / "report.md").read_text()
    png = (out / "learning-curves.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    # each arm's printed `qagen train` line trains the same configuration
    import shlex

    from typer.testing import CliRunner

    from qagen.cli import app

    line = rep["runs"]["1"]["symbolic"]["train_cmd"]
    # the protocol is TrainConfig's default: the line names only what the benchmark varies
    assert line.startswith("qagen train ") and "--tied-qk-init" not in line and "--features" not in line
    args = shlex.split(line)[1:]
    again = tmp_path / "again"
    args[args.index("--out") + 1] = str(again)
    r = CliRunner().invoke(app, [*args, "--quiet"])
    assert r.exit_code == 0, r.output
    first = read_json(out / "seed-1" / "symbolic" / "config.json")
    second = read_json(again / "config.json")
    assert {k: v for k, v in first.items() if k not in ("out", "progress")} == {
        k: v for k, v in second.items() if k not in ("out", "progress")}


def test_plain_qagen_train_trains_what_the_symbolic_arm_trains(corpus, tmp_path):
    """`qagen train --release R --replay B --out X --epochs E`, no protocol flag, gives the
    symbolic arm's model and features: the benchmark passes no protocol flag of its own."""
    from typer.testing import CliRunner

    from qagen.cli import app

    release, replay = corpus
    bench = load_script("benchmarks/train_symbolic_vs_blind.py", "symbolic_vs_blind_bench")
    out = tmp_path / "bench"
    argv = [
        "--release", str(release), "--replay", str(replay), "--out", str(out), "--seeds", "0",
        "--arms", "symbolic", "--max-episodes", "8", "--epochs", "1", "--eval-episodes", "3",
    ]  # fmt: skip
    bench.main(argv)
    arm = read_json(out / "seed-0" / "symbolic" / "config.json")
    plain = tmp_path / "plain"
    r = CliRunner().invoke(app, ["train", "--release", str(release), "--replay", str(replay),
                                 "--out", str(plain), "--epochs", "1", "--quiet"])
    assert r.exit_code == 0, r.output
    mine = read_json(plain / "config.json")
    protocol = ("features", "model", "model_shape", "tied_qk_init", "match_loss", "lr", "batch_size",
                "shuffle_examples", "length_group_batches", "questions_per_type", "questions_per_qtype",
                "max_frame_tokens", "bridge_channels")
    assert {k: mine[k] for k in protocol} == {k: arm[k] for k in protocol}
    assert arm["features"] == "symbolic_tokens" and arm["match_loss"] > 0 and arm["tied_qk_init"] > 0
    ckpt = lambda run: read_json(sorted((run / "checkpoints").glob("epoch-*"))[-1] / "checkpoint.json")  # noqa: E731
    # the same model but for the vocabulary: the benchmark trains no summaries, whose words the
    # plain run's tokenizer holds too
    shape = lambda run: {**ckpt(run)["model_args"], "t5_config": {  # noqa: E731
        k: v for k, v in ckpt(run)["model_args"]["t5_config"].items() if k != "vocab_size"}}
    assert shape(plain) == shape(out / "seed-0" / "symbolic")


def test_temporal_baselines_come_from_the_audit_and_reports_rebuild(corpus, tmp_path):
    from qagen.plumbing.fileio import write_json

    bench = load_script("benchmarks/train_symbolic_vs_blind.py", "symbolic_vs_blind_bench")
    context = {"best": 0.6, "best_baseline": "room"}
    split = {"best": 0.5, "best_baseline": "question_majority", "context": context}
    write_json(tmp_path / "audit.json", {"baselines": ["question_majority"], "qtypes": {
        "simple_just_before": {"splits": {"valid_seen": split}}}})  # fmt: skip
    got = bench.audit_baselines(tmp_path, ["simple_just_before", "complex_just_after"], ["valid_seen"])
    assert got == {"simple_just_before": {"valid_seen": {
        "text": (0.5, "question_majority"), "place": (0.6, "room")}}}  # fmt: skip
    assert bench.audit_baselines(tmp_path / "none", ["simple_just_before"], ["valid_seen"]) == {}
    release, replay = corpus
    out = tmp_path / "bench"
    argv = [
        "--release", str(release), "--replay", str(replay), "--out", str(out), "--seeds", "0",
        "--arms", "scene,symbolic", "--max-episodes", "8", "--epochs", "1", "--eval-episodes", "3",
        "--questions-per-type", "1",
    ]  # fmt: skip
    bench.main(argv)
    first = read_json(out / "report.json")
    (out / "report.json").unlink()
    bench.main([*argv, "--report-only"])
    again = read_json(out / "report.json")
    assert again["runs"] == first["runs"] and again["wall_seconds"] is None
