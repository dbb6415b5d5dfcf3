"""The word-level tokenizer built from the corpus."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import pytest

from qagen.train.tokenizer import build_word_tokenizer, detokenize, load_tokenizer

pytestmark = pytest.mark.train


def test_t5_special_ids_and_eos():
    tok = build_word_tokenizer(["Did you see a Mug?", "yes"])
    assert (tok.pad_token_id, tok.eos_token_id, tok.unk_token_id) == (0, 1, 2)
    ids = tok("did you see a mug?")["input_ids"]
    assert ids[-1] == 1 and 2 not in ids
    assert tok("did you see a cat?")["input_ids"].count(2) == 1  # unknown word


def test_vocab_independent_of_text_order_and_min_count():
    texts = ["b a a", "c a", "b"]
    v1 = build_word_tokenizer(texts).get_vocab()
    assert v1 == build_word_tokenizer(list(reversed(texts))).get_vocab()
    assert v1["a"] == 3  # most frequent word gets the first free id
    assert "c" not in build_word_tokenizer(texts, min_count=2).get_vocab()


def test_round_trip_and_save(tmp_path):
    tok = build_word_tokenizer(["First, pick up the apple. Then walk to the fridge."])
    text = "First, pick up the apple."
    assert detokenize(tok.decode(tok(text)["input_ids"], skip_special_tokens=True)) == text.lower()
    tok.save_pretrained(tmp_path / "tok")
    tok2 = load_tokenizer(tmp_path / "tok")
    assert tok2(text)["input_ids"] == tok(text)["input_ids"]
