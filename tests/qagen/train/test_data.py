"""Reading shards, drawing epochs, holdout filtering and batch collation."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import numpy as np
import pytest
import torch

from qagen.plumbing.fileio import write_json
from qagen.plumbing.schema import (
    EITHER_OR_QTYPES,
    QUESTION_QTYPES,
    SUMMARY_QTYPES,
    TEMPORAL_QTYPES,
    YES_NO_QTYPES,
)
from qagen.train.data import (
    Example,
    apply_holdout,
    collate,
    epoch_examples,
    group_by_episode,
    read_holdout,
    read_split,
    sample_episodes,
    to_examples,
)
from qagen.train.tokenizer import build_word_tokenizer

pytestmark = pytest.mark.train


def _ex(ep, qtype, k, q="Did you see a mug?", a="yes", split="train"):
    return Example(f"{ep}/{qtype}/{k:02d}", split, ep, f"task/{ep}", qtype, q, a)


def test_read_split_follows_manifest(corpus):
    release, _ = corpus
    df = read_split(release, "valid_seen")
    assert set(df["split"]) == {"valid_seen"}
    assert df["question_id"].is_monotonic_increasing
    assert df["episode_id"].nunique() == 3


def test_read_split_names_missing_column(tmp_path, corpus):
    import shutil

    import pyarrow.parquet as pq

    release, _ = corpus
    bad = tmp_path / "rel"
    shutil.copytree(release, bad)
    t = pq.read_table(bad / "train/part-00000.parquet").drop(["answer"])
    pq.write_table(t, bad / "train/part-00000.parquet")
    with pytest.raises(ValueError, match=r"part-00000.parquet: column 'answer' missing"):
        read_split(bad, "train")


def test_epoch_has_each_summary_and_one_question_per_type():
    exs = [
        _ex(ep, q, k)
        for ep in ("e1", "e2", "e3")
        for q in (*SUMMARY_QTYPES, *QUESTION_QTYPES[:3])
        for k in range(4)
    ]
    by_ep = group_by_episode(exs)
    epoch = epoch_examples(by_ep, seed=0, epoch=1)
    assert len(epoch) == 3 * 5
    for ep in ("e1", "e2", "e3"):
        qtypes = [e.qtype for e in epoch if e.episode_id == ep]
        assert sorted(qtypes) == sorted((*SUMMARY_QTYPES, *QUESTION_QTYPES[:3]))
    # episodes come in contiguous runs (one visit per episode per epoch)
    runs = [epoch[i].episode_id for i in range(0, len(epoch), 5)]
    assert sorted(runs) == ["e1", "e2", "e3"]
    assert epoch == epoch_examples(by_ep, seed=0, epoch=1)  # reproducible
    others = [epoch_examples(by_ep, seed=0, epoch=e) for e in range(2, 8)]
    assert any(o != epoch for o in others)  # draws change between epochs
    assert len(epoch_examples(by_ep, 0, 1, questions_per_type=2)) == 3 * (2 + 3 * 2)


def test_sample_episodes_is_seeded_not_ordered():
    ids = [f"ep{i:03d}" for i in range(100)]
    a = sample_episodes(ids, 10, seed=0)
    assert a == sample_episodes(list(reversed(ids)), 10, seed=0)
    assert a != ids[:10] and a == sorted(a) and len(a) == 10
    assert sample_episodes(ids, 10, seed=1) != a
    assert sample_episodes(ids, None, 0) == ids


def test_holdout_drops_summaries_and_optionally_qa(corpus):
    release, _ = corpus
    hs = read_holdout(release, 0)
    held = hs["episodes"]["train"]
    df = read_split(release, "train")
    keep = apply_holdout(df, held, "keep")
    in_held = keep[keep["episode_id"].isin(held)]
    assert len(in_held) > 0 and not in_held["qtype"].isin(SUMMARY_QTYPES).any()
    assert len(keep[~keep["episode_id"].isin(held)]) == len(df[~df["episode_id"].isin(held)])
    drop = apply_holdout(df, held, "drop")
    assert not drop["episode_id"].isin(held).any()
    with pytest.raises(ValueError, match="no holdout set with id 7"):
        read_holdout(release, 7)


@pytest.mark.parametrize(
    ("qa", "kept"),
    [
        ("temporal", set(TEMPORAL_QTYPES)),
        ("nontemporal", set(YES_NO_QTYPES) | set(EITHER_OR_QTYPES)),
        ("keep", set(QUESTION_QTYPES)),
        ("drop", set()),
    ],
)
def test_holdout_arms_keep_only_their_question_types(corpus, qa, kept):
    release, _ = corpus
    held = read_holdout(release, 0)["episodes"]["train"]
    df = read_split(release, "train")
    out = apply_holdout(df, held, qa)
    in_held = out[out["episode_id"].isin(held)]
    before = df[df["episode_id"].isin(held) & df["qtype"].isin(kept)]
    assert set(in_held["qtype"]) == set(before["qtype"]) <= kept
    assert in_held["question_id"].tolist() == before["question_id"].tolist()
    others = df[~df["episode_id"].isin(held)]
    assert out[~out["episode_id"].isin(held)]["question_id"].tolist() == others["question_id"].tolist()


def test_holdout_file_elsewhere_and_bad_arm(corpus, tmp_path):
    release, _ = corpus
    write_json(tmp_path / "h.json", {"sets": [{"id": 3, "types": ["Mug"], "episodes": {"train": ["x"]}}],
                                      "type_words": {"Mug": ["mug"]}})
    h = read_holdout(release, 3, tmp_path / "h.json")
    assert h["episodes"] == {"train": {"x"}} and h["type_words"] == {"Mug": ["mug"]}
    with pytest.raises(FileNotFoundError, match="nothere.json: holdout file not found"):
        read_holdout(release, 0, tmp_path / "nothere.json")
    with pytest.raises(ValueError, match="holdout_qa"):
        apply_holdout(read_split(release, "train"), set(), "some")


def test_collate_shares_and_left_pads_frames():
    tok = build_word_tokenizer(["Did you see a mug?", "yes", "no"])
    feats = {"e1": np.full((3, 4, 1, 1), 1.0, np.float32), "e2": np.full((1, 4, 1, 1), 2.0, np.float32)}
    exs = [
        _ex("e1", "object_yes_no", 0),
        _ex("e2", "object_yes_no", 0, a="no"),
        _ex("e1", "object_yes_no", 1),
    ]
    b = collate(exs, lambda ex: feats[ex.episode_id], tok, max_question_len=16, max_answer_len=8)
    assert b.frames.shape == (2, 3, 4, 1, 1)  # one entry per distinct episode
    assert b.episode_index.tolist() == [0, 1, 0]
    assert b.frame_mask.tolist() == [[1, 1, 1], [0, 0, 1]]
    assert torch.all(b.frames[1, :2] == 0) and torch.all(b.frames[1, 2] == 2.0)
    eos = tok.eos_token_id
    assert b.labels.tolist() == [
        [tok.convert_tokens_to_ids("yes"), eos],
        [tok.convert_tokens_to_ids("no"), eos],
        [tok.convert_tokens_to_ids("yes"), eos],
    ]
    assert b.input_ids[:, -1].tolist() == [eos] * 3


def test_collate_masks_label_padding_and_truncates():
    tok = build_word_tokenizer(["q", "one two three four five six"])
    exs = [
        _ex("e", "long_summary", 0, q="q", a="one two three four five six"),
        _ex("e", "short_summary", 0, q="q", a="one"),
    ]
    b = collate(exs, lambda ex: np.zeros((1, 2, 1, 1), np.float32), tok, 8, max_answer_len=4)
    assert b.labels.shape == (2, 4)
    assert b.labels[0, -1].item() == tok.eos_token_id  # truncation keeps the end-of-sequence token
    assert b.labels[1].tolist()[2:] == [-100, -100]


def test_to_examples_keeps_columns(corpus):
    release, _ = corpus
    exs = to_examples(read_split(release, "train"))
    assert all(ex.split == "train" and ex.episode_id and ex.question for ex in exs)
