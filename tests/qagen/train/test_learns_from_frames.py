"""Sanity: the tiny model must learn a question whose answer only the frames hold.

Fake episodes whose frames are multi-hots of object types; "was there a thingN?" is "yes"
exactly when some frame has channel N. The questions are the same for every episode, so a
model that ignores the frames (or misreads them: padding, masks, episode alignment) stays
near the base rate. Through the real tokenizer, collate and FrameT5 code paths.
"""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import numpy as np
import pytest
import torch

from qagen.train.data import Example, collate
from qagen.train.model import FrameT5, build_t5
from qagen.train.tokenizer import build_word_tokenizer

pytestmark = pytest.mark.train

N_TYPES = 6


def _episodes(rng, n):
    eps = {}
    for e in range(n):
        t = int(rng.integers(2, 9))  # different lengths: left-padding and masks are exercised
        x = np.zeros((t, N_TYPES, 1, 1), np.float32)
        x[np.arange(t), rng.integers(0, N_TYPES, size=t)] = 1.0
        eps[f"ep{e:02d}"] = x
    return eps


def _examples(eps):
    out = []
    for ep, x in eps.items():
        seen = x.max(axis=0)[:, 0, 0] > 0
        for c in range(N_TYPES):
            answer = "yes" if seen[c] else "no"
            out.append(
                Example(f"{ep}/{c}", "train", ep, "", "object_yes_no", f"Was there a thing{c}?", answer)
            )
    return out


def _accuracy(model, tok, exs, frames_of):
    model.eval()
    b = collate(exs, frames_of, tok, 16, 4, with_labels=False)
    pred = tok.batch_decode(model.generate(b, 3), skip_special_tokens=True)
    return float(np.mean([p.strip() == ex.answer for p, ex in zip(pred, exs, strict=True)]))


def test_tiny_model_learns_object_presence_from_frames():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        rng = np.random.default_rng(0)
        eps = _episodes(rng, 48)
        exs = _examples(eps)
        base = max(np.mean([ex.answer == "yes" for ex in exs]), np.mean([ex.answer == "no" for ex in exs]))
        tok = build_word_tokenizer(t for ex in exs for t in (ex.question, ex.answer))
        torch.manual_seed(0)
        model = FrameT5(build_t5("tiny", len(tok)), (N_TYPES, 1, 1), (1024, 128, 32))
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)
        frames_of = lambda ex: eps[ex.episode_id]  # noqa: E731
        for _ in range(200):
            model.train()
            batch = collate([exs[i] for i in rng.choice(len(exs), 32, replace=False)], frames_of, tok, 16, 4)
            loss = model(batch)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
        acc = _accuracy(model, tok, exs, frames_of)
        assert base < 0.75 and acc > 0.9, (base, acc)
    finally:
        torch.set_num_threads(threads)
