"""Metric functions on known cases."""

from __future__ import annotations

import pytest

from qagen.train.metrics import (
    bleu,
    exact_match,
    markdown_table,
    object_recall,
    rouge,
    score_group,
    score_predictions,
    unigram_precision,
)

from ...extras import need

pytestmark = pytest.mark.train


def test_exact_match_ignores_case_spacing_and_punctuation_only():
    assert exact_match("Yes", "yes")
    assert exact_match("put the mug in the sink .", "Put the mug in the sink.")
    assert not exact_match("put the mug in the sink", "put a mug in the sink")
    assert not exact_match("", "no")


def test_unigram_precision_clips_counts():
    assert unigram_precision("the the the", "the cat") == pytest.approx(1 / 3)
    assert unigram_precision("pick up the mug", "pick up the apple") == pytest.approx(3 / 4)
    assert unigram_precision("", "x y") == 0.0


def test_rouge_and_bleu_known_values():
    need("score")
    r = rouge(["the cat sat"], ["the cat sat"])
    assert r == {"rouge1": 1.0, "rouge2": 1.0, "rougeL": 1.0}
    # "the cat" vs "the cat sat": P = 1, R = 2/3 → F1 = 0.8 (unigrams); bigram P=1, R=1/2 → 2/3
    r = rouge(["the cat"], ["the cat sat"])
    assert r["rouge1"] == pytest.approx(0.8) and r["rouge2"] == pytest.approx(2 / 3)
    assert bleu(
        ["walk to the table and pick up the mug"], ["walk to the table and pick up the mug"]
    ) == pytest.approx(100.0)
    assert bleu(["Walk to the table"], ["walk to the table"]) == pytest.approx(100.0)  # lower-cased
    assert bleu(["x y z w"], ["a b c d"]) == 0.0


def test_score_group_and_table():
    need("score")
    g = score_group(["yes", "no", "yes"], ["yes", "yes", "yes"], "object_yes_no")
    assert g["n"] == 3 and g["accuracy"] == pytest.approx(2 / 3) and "unigram_precision" not in g
    s = score_group(["walk to the table"], ["walk to the sofa"], "long_summary")
    assert s["accuracy"] == 0 and s["unigram_precision"] == pytest.approx(0.75) and "bleu" in s
    rows = [
        {"column": "seen", "qtype": "object_yes_no", "answer": "yes", "prediction": "yes"},
        {"column": "seen", "qtype": "object_either_or", "answer": "mug", "prediction": "cup"},
        {"column": "unseen", "qtype": "object_yes_no", "answer": "no", "prediction": "yes"},
    ]
    sc = score_predictions(rows)
    assert sc["seen"]["category:object"]["accuracy"] == 0.5
    assert sc["unseen"]["object_yes_no"]["accuracy"] == 0.0
    md = markdown_table(sc)
    assert "| object_yes_no | 100.0 (1) | 0.0 (1) |" in md
    assert "| object_either_or | 0.0 (1) | – (0) |" in md


def test_object_recall_counts_reference_mentions_named_by_the_prediction():
    words = {"Apple": ["apple"], "KeyChain": ["keychain", "keys", "key chain"], "Mug": ["mug"]}
    refs = [
        "go to the table, pick up the apple, go to the fridge",
        "pick up the keys, put the keys in the box",
        "pick up the mug, pick up the apple",
        "go to the sofa",
    ]
    preds = [
        "go to the table, pick up the apples",  # plural counts
        "pick up the pen, put the pen in the box",  # misses the keys
        "pick up the mug",  # names the mug, misses the apple
        "pick up the apple",  # the reference names no type: not counted, not penalized
    ]
    r = object_recall(preds, refs, words)
    assert (r["hits"], r["n"]) == (2, 4) and r["recall"] == pytest.approx(0.5)
    assert r["per_type"] == {
        "Apple": {"hits": 1, "n": 2},
        "KeyChain": {"hits": 0, "n": 1},
        "Mug": {"hits": 1, "n": 1},
    }
    none = object_recall(["a"], ["b"], words)
    assert none["n"] == 0 and "recall" not in none
