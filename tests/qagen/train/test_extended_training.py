"""The trainer on the extended config: its rows sampled beside the nine, scored per type, and the
symbolic text carrying what those types ask (instances at first sight, heat / cool / clean steps)."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import re

import pandas as pd
import pytest

from qagen.plumbing.fileio import read_json
from qagen.train.config import TrainConfig
from qagen.train.data import Example, epoch_examples, group_by_episode, read_extended
from qagen.train.evaluate import evaluate
from qagen.train.symbolic_text import SymbolicTokenFeatures, episode_words, target_words
from qagen.train.targets import state_targets
from qagen.train.trainer import train

from ...scripts import load_script

pytestmark = pytest.mark.train

EXTENDED = ("order_yes_no", "order_either_or", "count", "object_state_yes_no", "take_out", "seen_by")


def test_instances_are_numbered_at_their_first_sight():
    vis = [["Apple", "Mug"], ["Apple"], ["Apple", "Bowl"], ["Mug"], ["Cup"]]
    ids = [["Apple|a", "Mug|m"], ["Apple|a", "Apple|b"], ["Apple|c"], ["Mug|m"], ["Cup|x", "Cup|y"]]
    tgt = [[], ["PickupObject:Apple"], [], [], []]
    # the first instance is the type's mention; Bowl is in view without a named instance: once
    text = "apple, mug, pick up apple, apple 2, apple 3, bowl, cup, cup 2"
    assert episode_words(vis, tgt, 100, ids) == text
    # without instances, as before: each type once, the same words with the later instances left out
    assert episode_words(vis, tgt, 100) == "apple, mug, pick up apple, bowl, cup"


def test_plan_steps_name_heat_cool_clean_once_at_their_first_state():
    low = lambda i, h, a, o=None: {"idx": i, "high_idx": h, "action": a, "object_id": o,  # noqa: E731
                                   "receptacle_object_id": None}
    ep = {
        "high_pddl": [{"high_idx": 0, "action": "PickupObject", "args": ["apple"]},
                      {"high_idx": 1, "action": "HeatObject", "args": ["apple"]}],
        "low_actions": [low(0, 0, "PickupObject", "Apple|1"), low(1, 1, "OpenObject", "Microwave|1"),
                        low(2, 1, "ToggleObjectOn", "Microwave|1")],
    }  # fmt: skip
    off = [["PickupObject:Apple"], ["OpenObject:Microwave"], ["ToggleObjectOn:Microwave"], []]
    assert state_targets(ep) == off
    on = state_targets(ep, plan_steps=True)
    assert on == [["PickupObject:Apple"], ["HeatObject:apple", "OpenObject:Microwave"],
                  ["ToggleObjectOn:Microwave"], []]  # fmt: skip
    assert target_words("HeatObject:apple") == "heat apple"
    ep["high_pddl"][1]["args"] = [""]  # ALFRED has a few steps without an argument: no phrase
    assert state_targets(ep, plan_steps=True) == off
    vis = [[], [], [], []]
    assert episode_words(vis, on, 100) == "pick up apple, heat apple, open microwave, turn on microwave"


def test_extended_types_are_drawn_after_the_nine_without_changing_their_draws():
    exs = [
        Example(f"{ep}/{q}/{k}", "train", ep, "", q, "q", "a")
        for ep in ("e1", "e2", "e3")
        for q in ("long_summary", "object_yes_no", "simple_just_before", "count", "seen_by")
        for k in range(5)
    ]
    by_ep = group_by_episode(exs)
    nine = epoch_examples(by_ep, 0, 1, 2, {"simple_just_before": 1})
    both = epoch_examples(by_ep, 0, 1, 2, {"simple_just_before": 1, "seen_by": 3}, ("count", "seen_by"), 1)
    assert [e for e in both if e.qtype not in ("count", "seen_by")] == nine
    assert [e.qtype for e in both].count("count") == 3 and [e.qtype for e in both].count("seen_by") == 9


def test_config_takes_the_new_fields_and_old_configs_read_without_them():
    cfg = TrainConfig(release="r", out="o", extended="x", questions_per_qtype={"count": 1})
    d = cfg.to_dict()
    for k in ("extended", "extended_per_type", "frame_instances", "frame_plan_steps"):
        del d[k]
    old = TrainConfig.from_dict(d)
    assert (old.extended, old.frame_instances, old.frame_plan_steps) == (None, False, False)
    with pytest.raises(ValueError, match="frame_instances"):
        TrainConfig(release="r", out="o", features="scene", frame_instances=True)
    with pytest.raises(ValueError, match="questions_per_qtype"):
        TrainConfig(release="r", out="o", questions_per_qtype={"countt": 1})


def test_read_extended_wants_a_folder_of_that_config(extended_corpus):
    release, _, folder = extended_corpus
    assert set(read_extended(folder, "train")["qtype"]) == set(EXTENDED)
    with pytest.raises(ValueError, match="expected 'extended'"):
        read_extended(release, "train")


def test_the_numbered_text_gives_every_count_answer(extended_corpus):
    """The count rows' answers, from the distinct instances in the states, are the highest number
    the frames write after the type (1: the type alone; 0: the type not in the text)."""
    _, replay, folder = extended_corpus
    src = SymbolicTokenFeatures(replay, 256, instances=True)
    rows = read_extended(folder, "valid_seen")
    rows = rows[rows["qtype"] == "count"]
    assert len(rows) and set(rows["answer"]) - {"0"}
    for r in rows.itertuples():
        words = re.match(r"how many (.+)s did you see\?", r.question)[1]
        text = src.frames("valid_seen", r.episode_id)
        phrases = text.split(", ")
        nums = [int(x.rsplit(" ", 1)[1]) for x in phrases if re.fullmatch(rf"{words} \d+", x)]
        assert str(max(nums, default=int(words in phrases))) == r.answer, (r.question, text)


def _cfg(release, replay, folder, out, **kw):
    base = dict(release=str(release), replay=str(replay), out=str(out), epochs=1, batch_size=16,
                progress=False, threads=1, questions_per_type=1, questions_per_qtype=None)
    return TrainConfig(**{**base, **kw})


def test_train_and_eval_with_the_extended_rows(extended_corpus, tmp_path):
    release, replay, folder = extended_corpus
    nine = train(_cfg(release, replay, folder, tmp_path / "nine"))
    cfg = _cfg(release, replay, folder, tmp_path / "ext", extended=str(folder), extended_per_type=2,
               frame_instances=True)
    res = train(cfg)
    ext = read_extended(folder, "train")
    per = ext.groupby(["episode_id", "qtype"]).size().clip(upper=2)
    # every episode's nine-type draws, plus up to 2 of each extended type
    assert res["examples_per_epoch"] == nine["examples_per_epoch"] + int(per.sum())
    assert res["extended_rows"] == len(ext)
    ck = read_json(sorted((tmp_path / "ext/checkpoints").glob("epoch-*"))[-1] / "checkpoint.json")
    assert ck["features"]["instances"] is True and "instances" not in read_json(
        sorted((tmp_path / "nine/checkpoints").glob("epoch-*"))[-1] / "checkpoint.json")["features"]
    rep = evaluate(cfg.out, tmp_path / "eval", splits=("valid_seen", "valid_unseen"), max_episodes=2,
                   progress=False)
    assert "extended" in rep and not any(q in rep["scores"]["seen"] for q in EXTENDED)
    for split, col in (("valid_seen", "seen"), ("valid_unseen", "unseen")):
        preds = pd.read_parquet(tmp_path / "eval/extended/predictions" / f"{split}.parquet")
        nine_eps = set(pd.read_parquet(tmp_path / "eval/predictions" / f"{split}.parquet")["episode_id"])
        want = read_extended(folder, split)
        want = want[want["episode_id"].isin(nine_eps)]  # the same episodes as the nine's sample
        assert sorted(preds["question_id"]) == sorted(want["question_id"])
        scores = rep["extended"]["scores"][col]
        for q in EXTENDED:
            got = preds[preds["qtype"] == q]
            assert scores[q]["n"] == len(got)
            assert scores[q]["accuracy"] == pytest.approx(got["correct"].mean())
        assert preds.loc[preds["qtype"] == "count", "category"].eq("object").all()
    assert "Extended types" in (tmp_path / "eval/metrics.md").read_text()
    # the nine types' scores do not see the extended rows
    plain = evaluate(cfg.out, tmp_path / "eval2", splits=("valid_seen", "valid_unseen"), max_episodes=2,
                     progress=False, extended=False)
    assert "extended" not in plain and plain["scores"] == rep["scores"]


def test_benchmark_reports_every_extended_type_for_the_three_arms(extended_corpus, tmp_path):
    release, replay, folder = extended_corpus
    from qagen.plumbing.fileio import write_json

    bench = load_script("benchmarks/train_symbolic_vs_blind.py", "symbolic_vs_blind_bench_ext")
    out = tmp_path / "bench"
    # the folder's audit: the report shows its baselines beside the arms
    audit = {"qtypes": {"count": {"splits": {"valid_seen": {
        "best": 0.25, "best_baseline": "answer_prior", "context": {"room_best": 0.3}}}}}}  # fmt: skip
    write_json(folder / "audit.json", audit)
    argv = [
        "--release", str(release), "--replay", str(replay), "--extended", str(folder), "--out", str(out),
        "--seeds", "0", "--jobs", "1", "--max-episodes", "8", "--epochs", "1", "--eval-episodes", "0",
        "--questions-per-type", "1",
    ]  # fmt: skip
    rc = bench.main(argv)
    rep = read_json(out / "report.json")
    assert rc in (0, 1) and rep["passed"] == (rc == 0)
    for arm in ("blind", "scene", "symbolic"):
        cfg = read_json(out / "seed-0" / arm / "config.json")
        assert cfg["extended"] == str(folder)
        assert cfg["frame_instances"] is cfg["frame_plan_steps"] is (arm == "symbolic")
    leads = rep["extended_leads"]["0"]
    md = (out / "report.md").read_text()
    for split, col in (("valid_seen", "seen"), ("valid_unseen", "unseen")):
        assert set(leads[split]) == set(EXTENDED)
        for q, c in leads[split].items():
            ev = read_json(out / "seed-0" / "symbolic" / "eval" / "epoch-0001" / "metrics.json")
            assert c["symbolic"] == round(100 * ev["extended"]["scores"][col][q]["accuracy"], 1)
            assert c["symbolic_over_scene"] == round(c["symbolic"] - c["scene"], 1)
            assert c["symbolic_over_blind"] == round(c["symbolic"] - c["blind"], 1)
            assert f"| 0 | {split} | {q} | {c['n']} | {c['blind']:.1f} | {c['scene']:.1f} | " in md
    assert (leads["valid_seen"]["count"]["text_baseline"], leads["valid_seen"]["count"]["room_baseline"]) \
        == (25.0, 30.0)
    assert "text_baseline" not in leads["valid_unseen"]["count"]
    # every valid episode scored: each extended row of both valid splits once per arm
    n = sum(len(read_extended(folder, s)) for s in ("valid_seen", "valid_unseen"))
    assert sum(c["n"] for per in leads.values() for c in per.values()) == n
    # the symbolic arm's printed `qagen train` line names the extended options
    line = rep["runs"]["0"]["symbolic"]["train_cmd"]
    assert "--extended" in line and "--frame-instances" in line and "--frame-plan-steps" in line
