"""``qagen prompts`` and its reference readers on a synthetic build: the episode text, made from
the release alone, holds what the robot saw and did and nothing of the plan's text; the rule
answers every object question from it, the blind prompt through the same rule is chance; each
type's prompt says its answer format with a worked example from train."""

from __future__ import annotations

import json
import shutil

import orjson
import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qagen.cli import app
from qagen.corpus.visibility import load_visibility
from qagen.evaluate.prompts import FORMATS, episode_views, prompt_records, release_fingerprint, write_jsonl
from qagen.evaluate.readers import answer, parse_episode, read
from qagen.evaluate.score import score
from qagen.plumbing.errors import UsageError
from qagen.plumbing.text import words_of_type

from ..shard_edit import split_table

SPLITS = ("valid_seen", "valid_unseen")


@pytest.fixture(scope="module")
def records(built):
    _, release = built
    return {s: prompt_records(release, None, s) for s in SPLITS}  # the release alone


def test_the_episode_text_lists_every_surely_seen_type_and_no_other(built, records):
    replay, release = built
    for split in SPLITS:
        vis = load_visibility(replay, split)
        views = episode_views(release, split)
        assert views, split
        for ep, view in views.items():
            saw = {w for s in parse_episode(view.text()) for w in s.saw}
            assert saw == {words_of_type(t) for t in vis[ep].seen}, ep


def test_the_uncertain_line_is_the_episodes_config_s(built, records):
    """The union of the episode's uncertain_types less every type surely seen at some state."""
    _, release = built
    for split in SPLITS:
        rows = pd.read_parquet(release / "episodes" / split)
        for ep, g in rows.groupby("episode_id"):
            seen = {t for ts in g["seen_types"] for t in ts}
            maybe = {t for ts in g["uncertain_types"] for t in ts} - seen
            assert episode_views(release, split)[ep].near == tuple(sorted({words_of_type(t) for t in maybe}))
    assert any(episode_views(release, s)[e].near for s in SPLITS for e in episode_views(release, s))


def test_the_text_is_the_same_with_the_replay_and_the_replay_serves_older_releases(built, tmp_path):
    replay, release = built
    assert prompt_records(release, replay, "valid_seen") == prompt_records(release, None, "valid_seen")
    # a release without an episodes config (generator < 5): the replay tables give the same steps
    old = tmp_path / "old"
    shutil.copytree(release, old, ignore=shutil.ignore_patterns("episodes"))
    m = orjson.loads((old / "manifest.json").read_bytes())
    del m["episode_shards"]
    (old / "manifest.json").write_bytes(orjson.dumps(m))
    for split in SPLITS:
        new, var = episode_views(release, split), episode_views(old, split, replay)
        assert new.keys() == var.keys()
        assert all(new[e].steps == var[e].steps for e in new)
    with pytest.raises(UsageError, match="--replay: .* has no episodes config for valid_seen"):
        prompt_records(old, None, "valid_seen")


def test_each_type_says_its_answer_format_with_a_worked_example_from_train(built, records):
    _, release = built
    train = pd.read_parquet(release / "train").set_index("question_id")
    got = {}
    for rec in records["valid_seen"] + records["valid_unseen"]:
        ex = rec["example"]
        assert rec["format"] in FORMATS.values()
        assert f"{rec['format']} An example, about another episode:\nQuestion: {ex['question']}\n" \
               f"Answer: {ex['answer']}\n\nQuestion: {rec['question']}\nAnswer:" in rec["prompt"]
        row = train.loc[ex["question_id"]]  # a train row, shown with its own answer
        assert (row["question"], row["answer"]) == (ex["question"], ex["answer"])
        assert row["episode_id"] != rec["episode_id"]
        if rec["split"] != "ood":
            assert row["qtype"] == rec["qtype"]
        got.setdefault(rec["qtype"], set()).add(ex["question_id"])
    assert all(len(ids) == 1 for ids in got.values())  # one example per type, whatever the split
    yes_no = {r["qtype"] for r in records["valid_seen"] if r["format"] == FORMATS["yes_no"]}
    assert {"object_yes_no", "simple_action_yes_no", "ood_ordinary"} <= yes_no
    # in train, the example is never about the prompt's own episode
    for rec in prompt_records(release, None, "train", ood=False):
        assert train.loc[rec["example"]["question_id"], "episode_id"] != rec["episode_id"]
    ids = {r["example"]["question_id"] for r in records["valid_seen"]}
    assert {r["example"]["question_id"] for r in prompt_records(release, None, "valid_seen", seed=1)} != ids


def test_prompts_carry_the_release_s_fingerprint_and_frames(built, records):
    _, release = built
    fp = release_fingerprint(release)
    assert fp.startswith("sha256:") and len(fp) == 7 + 64
    assert all(r["release"] == fp for s in SPLITS for r in records[s])
    rows = pd.read_parquet(release / "episodes" / "valid_seen")
    n = rows.groupby("episode_id").size()
    frames = [r["frames"] for r in records["valid_seen"]]
    # a build without ALFRED names no frames; where it names them there is one per state
    assert all(f is None for f in frames) or all(len(f) == n[r["episode_id"]]
                                                 for f, r in zip(frames, records["valid_seen"], strict=True))


def test_the_episode_text_holds_no_plan_text_nor_annotation(built, records):
    replay, release = built
    for split in SPLITS:
        path = replay / "episodes" / f"{split}.parquet"
        t = pq.read_table(path, columns=["episode_id", "qa_view"]).to_pylist()
        human = {r["episode_id"]: orjson.loads(r["qa_view"]).get("annotations", []) for r in t}
        summaries = split_table(release, split).to_pandas()
        summaries = summaries[summaries["category"] == "summary"]
        assert len(summaries) and any(rec["split"] != "ood" for rec in records[split]), split
        for rec in records[split]:
            if rec["split"] == "ood":
                continue
            text = rec["episode"]
            assert "go to" not in text  # where a walk went is the plan's argument: never said
            for ann in human[rec["episode_id"]]:
                for sentence in [ann["task_desc"], *ann["high_descs"]]:
                    assert sentence.strip().lower().rstrip(".") not in text.lower()
            for a in summaries[summaries["episode_id"] == rec["episode_id"]]["answer"]:
                assert a not in text


def test_the_rule_answers_every_object_question_and_blind_is_chance(built, records):
    replay, release = built
    preds = [p for s in SPLITS for p in read(records[s])]
    rep = score(release, preds)
    assert rep["problems"]["missing"] == rep["problems"]["unknown"] == 0
    for col in ("seen", "unseen"):
        assert rep["scores"][col]["category:object"]["accuracy"] == 1.0
        assert rep["ood"][col]["category:ood"]["accuracy"] == 1.0
    blind = [p for s in SPLITS for p in read(prompt_records(release, None, s, blind=True))]
    assert all(p["question"] and p["release"] == release_fingerprint(release) for p in preds)
    brep = score(release, blind)
    for col in ("seen", "unseen"):
        yn = brep["scores"][col]["object_yes_no"]
        assert yn["accuracy"] == 0.5  # every "no": the release balances yes and no exactly
        assert brep["scores"][col]["category:temporal"]["accuracy"] == 0.0


def test_ood_questions_are_asked_beside_an_episode_of_the_split(built, records):
    _, release = built
    eps = set(pd.read_parquet(release / "valid_seen")["episode_id"])
    ood = [r for r in records["valid_seen"] if r["split"] == "ood"]
    assert ood and all(r["column"] == "seen" and r["episode_id"] in eps and r["episode"] for r in ood)
    assert answer(ood[0]) == "no"


def test_prompts_are_deterministic_and_the_cli_answers_them(built, tmp_path):
    replay, release = built
    args = ["prompts", "--release", str(release), "--split", "valid_unseen", "--replay", str(replay)]
    r = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "a.jsonl"), "--rule"])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "b.jsonl")])
    assert r.exit_code == 0 and not (tmp_path / "b.predictions.jsonl").exists()
    assert (tmp_path / "a.jsonl").read_bytes() == (tmp_path / "b.jsonl").read_bytes()
    first = json.loads((tmp_path / "a.jsonl").read_text().splitlines()[0])
    assert first["prompt"].endswith(f"Question: {first['question']}\nAnswer:")
    assert first["episode"] in first["prompt"]
    s = CliRunner().invoke(app, ["score", str(tmp_path / "a.predictions.jsonl"), "--release", str(release)])
    assert s.exit_code == 0, s.output
    assert "| Question type | unseen acc % (n) |" in s.stdout  # valid_unseen only: one column
    assert "| object_yes_no | 100.0 (" in s.stdout
    # the release alone: the same prompts
    r = CliRunner().invoke(app, [*args[:-2], "--out", str(tmp_path / "c.jsonl")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "c.jsonl").read_bytes() == (tmp_path / "a.jsonl").read_bytes()
    r = CliRunner().invoke(app, [*args[:-2], "--out", str(tmp_path / "c.jsonl"), "--blind"])
    assert r.exit_code == 0
    assert json.loads((tmp_path / "c.jsonl").read_text().splitlines()[0])["episode"] is None
    r = CliRunner().invoke(app, [*args[:4], "ood", "--out", str(tmp_path / "d.jsonl"), "--blind"])
    assert r.exit_code == 2 and "no episode split" in r.stderr


def test_write_jsonl_is_byte_stable(tmp_path):
    recs = [{"b": 1, "a": "x"}]
    write_jsonl(tmp_path / "x.jsonl", recs)
    assert (tmp_path / "x.jsonl").read_bytes() == b'{"a":"x","b":1}\n'


@pytest.mark.slow
def test_on_the_newest_release_the_rule_reads_every_object_answer():
    """The ceiling perfect perception gives: on the newest release's valid_seen the rule answers
    the object questions from the episode text made from the release alone (no replay)."""
    from ..release_synth import RELEASE_V1

    release = max(RELEASE_V1.parent.glob("v*/manifest.json"), key=lambda p: int(p.parent.name[1:])).parent
    rep = score(release, read(prompt_records(release, None, "valid_seen")))
    assert rep["scores"]["seen"]["category:object"]["accuracy"] == 1.0
    assert rep["scores"]["seen"]["category:action"]["accuracy"] > 0.75


def test_the_rule_on_the_extended_config_says_in_one_line_that_it_has_no_rule(tmp_path):
    """The extended config's types are known to the reader (their records), and none names a
    rule: --rule refuses in one line instead of calling a known type unknown."""
    from ..release_synth import RELEASE_V1

    made = RELEASE_V1.parent.glob("v*/extended/manifest.json")
    newest = max(made, key=lambda p: int(p.parent.parent.name[1:]))
    args = ["prompts", "--release", str(newest.parent), "--split", "valid_unseen",
            "--out", str(tmp_path / "e.jsonl")]
    r = CliRunner().invoke(app, [*args, "--rule"])
    assert r.exit_code == 1
    assert "has no reader rule" in r.output and "has no record" not in r.output
    assert not (tmp_path / "e.predictions.jsonl").exists()
