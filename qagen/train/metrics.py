"""The paper's metrics, as the trainer's evaluation uses them: one definition, in
:mod:`qagen.evaluate.metrics` (``qagen score`` needs no torch), re-exported here."""

from __future__ import annotations

from qagen.evaluate.metrics import (
    bleu,
    exact_match,
    markdown_table,
    normalize,
    object_recall,
    pct,
    rouge,
    score_group,
    score_predictions,
    unigram_precision,
)

__all__ = ["bleu", "exact_match", "markdown_table", "normalize", "object_recall", "pct", "rouge",
           "score_group", "score_predictions", "unigram_precision"]
