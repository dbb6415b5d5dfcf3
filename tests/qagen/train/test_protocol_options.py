"""The training options the CPU learning-evidence protocol uses: lr warmup, encoder queries
starting as keys, per-qtype question counts, T5 shape overrides; resume stays exact."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import dataclasses

import pytest
import torch

from qagen.plumbing.schema import QUESTION_QTYPES, SUMMARY_QTYPES
from qagen.train.checkpoint import load_checkpoint
from qagen.train.config import TrainConfig
from qagen.train.data import Example, epoch_examples, group_by_episode
from qagen.train.model import build_t5, tie_encoder_qk
from qagen.train.trainer import lr_at, train

pytestmark = pytest.mark.train


def test_warmup_ramps_the_learning_rate_then_holds_it():
    cfg = TrainConfig(release="r", out="o", lr=1e-3, warmup_steps=4)
    assert [lr_at(cfg, s) for s in range(6)] == pytest.approx([2.5e-4, 5e-4, 7.5e-4, 1e-3, 1e-3, 1e-3])
    assert lr_at(dataclasses.replace(cfg, warmup_steps=0), 0) == 1e-3
    with pytest.raises(ValueError, match="warmup_steps"):
        TrainConfig(release="r", out="o", warmup_steps=-1)


def test_tied_init_makes_each_encoder_query_its_key():
    t5 = build_t5("tiny", 50)
    tie_encoder_qk(t5, 0.5)
    for block in t5.encoder.block:
        att = block.layer[0].SelfAttention
        assert torch.equal(att.q.weight, 0.5 * att.k.weight)
    # the decoder keeps T5's own init
    dec = t5.decoder.block[0].layer[0].SelfAttention
    assert not torch.allclose(dec.q.weight, dec.k.weight)


def test_model_shape_overrides_the_named_config():
    t5 = build_t5("tiny", 50, {"d_model": 32, "num_layers": 1})
    assert t5.config.d_model == 32 and t5.config.num_layers == 1 and t5.config.num_decoder_layers == 2
    with pytest.raises(ValueError, match="model_shape: unknown"):
        TrainConfig(release="r", out="o", model_shape={"width": 3})
    with pytest.raises(ValueError, match="model_shape: only for"):
        TrainConfig(release="r", out="o", model="/some/folder", model_shape={"d_model": 32})


def test_per_qtype_counts_replace_the_common_one():
    exs = [
        Example(f"{ep}-{q}-{k}", "train", ep, "", q, "q?", "a")
        for ep in ("e1", "e2")
        for q in (*SUMMARY_QTYPES, *QUESTION_QTYPES[:3])
        for k in range(5)
    ]
    by_ep = group_by_episode(exs)
    q0, q1 = QUESTION_QTYPES[:2]
    epoch = epoch_examples(by_ep, 0, 1, questions_per_type=3, per_qtype={q0: 1, SUMMARY_QTYPES[0]: 0})
    count = {q: sum(e.qtype == q for e in epoch) for q in {e.qtype for e in exs}}
    assert count[q0] == 2 and count[q1] == 6 and count[SUMMARY_QTYPES[0]] == 0
    assert count[SUMMARY_QTYPES[1]] == 2
    with pytest.raises(ValueError, match="questions_per_qtype"):
        TrainConfig(release="r", out="o", questions_per_qtype={"no_such_qtype": 1})


def test_resume_with_warmup_and_tied_init_equals_uninterrupted(cfg_factory, tmp_path):
    kw = dict(warmup_steps=3, tied_qk_init=1.0, shuffle_examples=True, features="symbolic_tokens")
    full = cfg_factory(epochs=2, out=str(tmp_path / "full"), **kw)
    res = train(full)
    assert all(h["steps"] >= 1 for h in res["history"])
    part = dataclasses.replace(full, epochs=1, out=str(tmp_path / "part"))
    train(part)
    train(dataclasses.replace(part, epochs=2), resume=True)
    a, b = load_checkpoint(full.out), load_checkpoint(part.out)
    assert [h["loss"] for h in a.history] == pytest.approx([h["loss"] for h in b.history], rel=1e-6)
    for (k, va), vb in zip(a.model.state_dict().items(), b.model.state_dict().values(), strict=True):
        assert torch.equal(va, vb), k


def test_length_grouping_orders_each_run_of_batches():
    from qagen.train.trainer import length_grouped

    exs = [Example(f"q{i}", "train", f"e{i}", "", "object_yes_no", "q?", "a") for i in range(7)]
    n = {f"e{i}": v for i, v in enumerate([5, 1, 4, 2, 9, 3, 0])}
    out = length_grouped(exs, 3, lambda ex: n[ex.episode_id])
    assert [n[e.episode_id] for e in out] == [1, 4, 5, 2, 3, 9, 0]
    assert sorted(e.question_id for e in out) == sorted(e.question_id for e in exs)


def test_length_grouped_run_trains(cfg_factory, tmp_path):
    cfg = cfg_factory(epochs=1, features="symbolic_tokens", shuffle_examples=True, length_group_batches=2)
    res = train(cfg)
    assert res["examples_per_epoch"] > 0
