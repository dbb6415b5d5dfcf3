"""Bridge shapes, the T5 wrapper, one optimisation step, and loading a model from a local path."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import dataclasses

import numpy as np
import pytest
import torch

from qagen.train.data import Example, collate
from qagen.train.model import Bridge, FrameT5, build_t5
from qagen.train.tokenizer import build_word_tokenizer

pytestmark = pytest.mark.train


def test_bridge_paper_shapes():
    """2048×7×7 CLIP maps: 1×1 convs 2048→1024→128→32, flatten 1568, linear to the T5 width."""
    b = Bridge((2048, 7, 7), (1024, 128, 32), d_model=768)
    convs = [m for m in b.convs if isinstance(m, torch.nn.Conv2d)]
    assert [(c.in_channels, c.out_channels, c.kernel_size) for c in convs] == [
        (2048, 1024, (1, 1)),
        (1024, 128, (1, 1)),
        (128, 32, (1, 1)),
    ]
    assert (b.proj.in_features, b.proj.out_features) == (1568, 768)
    assert b(torch.randn(3, 2048, 7, 7)).shape == (3, 768)


def test_bridge_follows_feature_shape():
    b = Bridge((20, 1, 1), (16, 8), d_model=64)
    assert b.proj.in_features == 8
    assert b(torch.randn(5, 20, 1, 1)).shape == (5, 64)


def _batch(tok):
    exs = [
        Example("a/object_yes_no/00", "train", "a", "", "object_yes_no", "Did you see a mug?", "yes"),
        Example(
            "a/long_summary/00",
            "train",
            "a",
            "",
            "long_summary",
            "Describe what you did.",
            "Walk to the table. Pick up the mug.",
        ),
        Example("b/object_yes_no/00", "train", "b", "", "object_yes_no", "Did you see a mug?", "no"),
    ]
    feats = {"a": np.ones((4, 6, 2, 2), np.float32), "b": np.zeros((2, 6, 2, 2), np.float32)}
    return collate(exs, lambda ex: feats[ex.episode_id], tok, 16, 16)


def _model(tok, seed=0):
    torch.manual_seed(seed)
    return FrameT5(build_t5("tiny", len(tok)), (6, 2, 2), (16, 8))


def _tok():
    return build_word_tokenizer(
        ["Did you see a mug?", "yes", "no", "Describe what you did.", "Walk to the table. Pick up the mug."]
    )


def test_encoder_inputs_are_frames_then_question():
    tok = _tok()
    m, b = _model(tok), _batch(tok)
    embeds, mask = m.encoder_inputs(b)
    t, length = b.frames.shape[1], b.input_ids.shape[1]
    assert embeds.shape == (3, t + length, 64)
    # episode b has 2 of 4 frames: its first two (left padding) are masked out
    assert mask[2, :t].tolist() == [0, 0, 1, 1]
    assert torch.equal(mask[:, t:], b.attention_mask)
    assert torch.equal(embeds[:, t:], m.t5.get_input_embeddings()(b.input_ids))


def test_one_step_lowers_loss_on_fixed_batch():
    tok = _tok()
    m, b = _model(tok), _batch(tok)
    m.eval()  # no dropout: the two losses differ only by the step
    opt = torch.optim.Adam(m.parameters(), lr=1e-2)
    before = m(b)
    opt.zero_grad()
    before.backward()
    opt.step()
    with torch.no_grad():
        after = m(b)
    assert after.item() < before.item() - 1e-3
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in m.bridge.parameters())


def test_generate_returns_token_ids():
    tok = _tok()
    m, b = _model(tok), _batch(tok)
    m.eval()
    out = m.generate(b, max_new_tokens=5)
    assert out.shape[0] == 3 and out.shape[1] <= 6
    assert int(out.max()) < len(tok)


def test_model_from_local_path(tmp_path):
    """A path loads T5ForConditionalGeneration.from_pretrained + its tokenizer, never downloading."""
    from qagen.train.tokenizer import load_tokenizer

    tok = _tok()
    t5 = build_t5("tiny", len(tok))
    t5.save_pretrained(tmp_path / "m")
    tok.save_pretrained(tmp_path / "m")
    loaded = build_t5(str(tmp_path / "m"), None)
    assert loaded.config.d_model == 64
    for (k, v), (k2, v2) in zip(t5.state_dict().items(), loaded.state_dict().items(), strict=True):
        assert k == k2 and torch.equal(v, v2)
    tok2 = load_tokenizer(tmp_path / "m")
    assert tok2("Did you see a mug?")["input_ids"] == tok("Did you see a mug?")["input_ids"]


def test_unknown_model_name_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="neither one of tiny"):
        build_t5(str(tmp_path / "nope"), 10)


def test_loss_weighs_each_example_equally():
    """A long summary must not outweigh a one-word answer: batch loss = mean of per-example losses."""
    tok = _tok()
    m, b = _model(tok), _batch(tok)
    m.eval()
    with torch.no_grad():
        whole = m(b).item()
        singles = []
        for i in range(3):
            one = dataclasses.replace(
                b,
                episode_index=b.episode_index[i : i + 1],
                input_ids=b.input_ids[i : i + 1],
                attention_mask=b.attention_mask[i : i + 1],
                labels=b.labels[i : i + 1],
            )
            singles.append(m(one).item())
    assert whole == pytest.approx(sum(singles) / 3, rel=1e-5)


def test_match_loss_labels_a_question_word_by_whether_the_episode_text_has_it():
    """The auxiliary head's labels come from the inputs: 'mug' and 'sink' occur in the episode
    text, 'was', 'there', 'a', 'knife' and '?' do not (eos and padding are not words)."""
    from qagen.train.model import tie_encoder_qk

    texts = ["go to sink, mug, sink", "go to table", "was there a mug?", "was there a knife?", "yes", "no"]
    tok = build_word_tokenizer(texts)
    t5 = build_t5("tiny", len(tok))
    tie_encoder_qk(t5, 1.0)
    model = FrameT5(t5, (0, 0, 0), (8,), "tokens", match_head=True)
    exs = [
        Example("a/q/0", "train", "a", "", "object_yes_no", "was there a mug?", "yes"),
        Example("b/q/0", "train", "b", "", "object_yes_no", "was there a knife?", "no"),
    ]
    episode = {"a": "go to sink, mug, sink", "b": "go to table"}
    batch = collate(exs, lambda ex: episode[ex.episode_id], tok, 16, 8)
    with torch.no_grad():
        model.match_head.weight.zero_()
        model.match_head.bias.fill_(20.0)  # says "occurs" everywhere: the loss counts the words that do not
        hidden = torch.zeros(2, batch.frames.shape[1] + batch.input_ids.shape[1], t5.config.d_model)
        loss = model.match_loss(batch, hidden).item()
    # 10 words (5 per question: was, there, a, mug|knife, ?); only "mug" occurs in its episode
    assert loss == pytest.approx(20.0 * 9 / 10, rel=1e-6)
    model.match_weight = 1.0
    base = FrameT5(t5, (0, 0, 0), (8,), "tokens")
    with torch.no_grad():
        base.frame_segment.copy_(model.frame_segment)
        # the head's loss, at its weight, is added to the answer's
        assert model(batch).item() == pytest.approx(base(batch).item() + loss, rel=1e-5)
