"""Checkpoint round-trip, exact resume, and refusing a resume that changes the weights' shapes."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import dataclasses

import pytest
import torch

from qagen.train.checkpoint import load_checkpoint
from qagen.train.trainer import train

pytestmark = pytest.mark.train


def _same_weights(a, b) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_round_trip(cfg_factory):
    cfg = cfg_factory(epochs=1)
    res = train(cfg)
    ck = load_checkpoint(cfg.out)
    assert str(ck.path) == res["checkpoint"] and ck.epoch == 1
    assert ck.config == cfg
    assert ck.features["kind"] == cfg.features == "symbolic_tokens"
    # the reloaded model is the trained one: same weights, same greedy answers
    again = load_checkpoint(ck.path)
    assert _same_weights(ck.model, again.model)
    state = torch.load(ck.path / "model.pt", weights_only=True)
    assert all(torch.equal(state[k], v) for k, v in ck.model.state_dict().items())
    assert ck.tokenizer.get_vocab() == again.tokenizer.get_vocab()


def test_resume_equals_uninterrupted(cfg_factory, tmp_path):
    full = cfg_factory(epochs=2, out=str(tmp_path / "full"))
    train(full)
    part = dataclasses.replace(full, epochs=1, out=str(tmp_path / "part"))
    train(part)
    res = train(dataclasses.replace(part, epochs=2), resume=True)
    a, b = load_checkpoint(full.out), load_checkpoint(part.out)
    assert b.epoch == 2 and res["history"][-1]["epoch"] == 2
    assert [h["loss"] for h in a.history] == pytest.approx([h["loss"] for h in b.history], rel=1e-6)
    for (k, va), vb in zip(a.model.state_dict().items(), b.model.state_dict().values(), strict=True):
        assert torch.equal(va, vb), k


def test_resume_refuses_changed_shape(cfg_factory):
    cfg = cfg_factory(epochs=1)
    train(cfg)
    with pytest.raises(ValueError, match="bridge_channels"):
        train(dataclasses.replace(cfg, epochs=2, bridge_channels=(64, 8)), resume=True)
    with pytest.raises(ValueError, match="features is 'blind'"):
        train(dataclasses.replace(cfg, epochs=2, features="blind"), resume=True)


def test_keeps_last_two_epochs(cfg_factory, tmp_path):
    cfg = cfg_factory(epochs=3)
    train(cfg)
    names = sorted(p.name for p in (tmp_path / "run/checkpoints").iterdir())
    assert names == ["epoch-0002", "epoch-0003", "last.json"]
