"""The paper's metrics and its Table-1 shaped report: the one definition ``qagen score`` and
``qagen eval`` share. Exact match, unigram precision and the tables need the core alone; ROUGE
and BLEU of the summaries need the ``score`` extra and are left out without it
(:func:`missing_metrics` says so), never torch.

- normalisation (:func:`normalize`, the only one): lower-case, every character that is neither a
  letter, a digit, ``_`` nor a space becomes a space, runs of spaces collapse to one and the ends
  are trimmed — "Put the mug in the sink." and "put the mug in the sink" are the same answer;
  nothing else is forgiven (articles, plurals, synonyms and word order all count);
- exact match (per qtype): normalised prediction == normalised reference — templated answers have
  one right spelling, but a word tokenizer lower-cases and re-spaces punctuation, which must not
  count as an error;
- unigram precision, for answers longer than one word: the share of predicted words found in
  the reference, counts clipped as in BLEU;
- ROUGE-1/2/L F-measure (``rouge-score``) and corpus BLEU (``sacrebleu``, lower-cased) for summaries;
- object recall, for the zero-shot protocol: of the (summary, object type) pairs where the reference
  names the type, the share where the prediction names it too (``qagen.release.holdout``'s whole-word rule).
"""

from __future__ import annotations

import importlib.util
import re
from collections import Counter
from collections.abc import Sequence
from typing import Any

from qagen.plumbing.qtypes import SPECS, order
from qagen.release.holdout import summary_mentions

_PUNCT = re.compile(r"[^\w\s]")


def normalize(text: str) -> str:
    """The answer normalisation of every exact-match score (see the module doc)."""
    return " ".join(_PUNCT.sub(" ", text.lower()).split())


def exact_match(pred: str, ref: str) -> bool:
    return normalize(pred) == normalize(ref)


def unigram_precision(pred: str, ref: str) -> float:
    p, r = normalize(pred).split(), Counter(normalize(ref).split())
    if not p:
        return 0.0
    return sum(min(c, r[w]) for w, c in Counter(p).items()) / len(p)


# metric → the package of the score extra it needs
EXTRA_METRICS = {"rouge": "rouge_score", "bleu": "sacrebleu"}


def _importable(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ImportError:  # an import hook that refuses it, a broken install
        return False


def missing_metrics() -> list[str]:
    """The summary metrics whose package is not installed (the score extra), in a fixed order."""
    return [m for m, mod in EXTRA_METRICS.items() if not _importable(mod)]


def rouge(preds: Sequence[str], refs: Sequence[str]) -> dict[str, float]:
    """Mean ROUGE-1/2/L F-measures in [0, 1]."""
    from rouge_score import rouge_scorer  # the score extra; exact match needs no package

    scorer = rouge_scorer.RougeScorer(["rouge1", "rouge2", "rougeL"], use_stemmer=False)
    keys = ("rouge1", "rouge2", "rougeL")
    sums = dict.fromkeys(keys, 0.0)
    for p, r in zip(preds, refs, strict=True):
        s = scorer.score(r, p)
        for k in keys:
            sums[k] += s[k].fmeasure
    n = max(len(preds), 1)
    return {k: v / n for k, v in sums.items()}


def bleu(preds: Sequence[str], refs: Sequence[str]) -> float:
    """Corpus BLEU in [0, 100]."""
    import sacrebleu

    return float(sacrebleu.corpus_bleu(list(preds), [list(refs)], lowercase=True).score)


def object_recall(
    preds: Sequence[str], refs: Sequence[str], type_words: dict[str, Sequence[str]]
) -> dict[str, Any]:
    """Pooled recall of object types: n = (reference, type) pairs that name the type, hits = those
    whose prediction names it too; per type as well. A type counts as named by
    :func:`qagen.release.holdout.summary_mentions` (whole words, plural allowed, the type's aliases)."""
    per: dict[str, list[int]] = {t: [0, 0] for t in sorted(type_words)}
    for p, r in zip(preds, refs, strict=True):
        for t, words in type_words.items():
            if summary_mentions(r, words):
                per[t][1] += 1
                per[t][0] += summary_mentions(p, words)
    hits, n = sum(h for h, _ in per.values()), sum(c for _, c in per.values())
    out: dict[str, Any] = {"n": n, "hits": hits}
    out["per_type"] = {t: {"hits": h, "n": c} for t, (h, c) in per.items()}
    if n:
        out["recall"] = hits / n
    return out


def score_group(preds: Sequence[str], refs: Sequence[str], qtype: str) -> dict[str, Any]:
    """Metrics of one (split, qtype) cell."""
    out: dict[str, Any] = {"n": len(refs)}
    if not refs:
        return out
    out["accuracy"] = sum(exact_match(p, r) for p, r in zip(preds, refs, strict=True)) / len(refs)
    multi = [(p, r) for p, r in zip(preds, refs, strict=True) if len(normalize(r).split()) > 1]
    if multi:
        out["unigram_precision"] = sum(unigram_precision(p, r) for p, r in multi) / len(multi)
        out["n_multiword"] = len(multi)
    if qtype in SPECS and SPECS[qtype].category == "summary":
        absent = missing_metrics()
        if "rouge" not in absent:
            out.update(rouge(preds, refs))
        if "bleu" not in absent:
            out["bleu"] = bleu(preds, refs)
    return out


def score_predictions(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """rows with column, qtype, answer, prediction → column → qtype (and "category:<c>") → metrics.
    A row with a ``config`` (a carried config's, :func:`qagen.evaluate.score.score`) counts in
    ``category:<config>:<c>``: a config's rows never move another's category means."""
    groups: dict[tuple[str, str], tuple[list[str], list[str]]] = {}
    for r in rows:
        cat = SPECS[r["qtype"]].category if r["qtype"] in SPECS else "?"  # a registered type too
        cat_key = f"category:{r['config']}:{cat}" if r.get("config") else f"category:{cat}"
        for key in (r["qtype"], cat_key):
            p, a = groups.setdefault((r["column"], key), ([], []))
            p.append(r["prediction"])
            a.append(r["answer"])
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for (col, key), (p, a) in sorted(groups.items()):
        qtype = key if not key.startswith("category:") else ""
        out.setdefault(col, {})[key] = score_group(p, a, qtype)
    return out


def pct(m: dict[str, Any] | None, key: str) -> str:
    if not m or key not in m:
        return "–"
    v = m[key] if key == "bleu" else 100 * m[key]
    return f"{v:.1f}"


def markdown_table(
    scores: dict[str, dict[str, dict[str, Any]]],
    columns: Sequence[str] = ("seen", "unseen"),
    title: str = "",
    baselines: dict[str, dict[str, dict[str, Any]]] | None = None,
) -> str:
    """Table 1 of the paper: rows = question types, columns = seen / unseen, exact-match %; with
    ``baselines`` (column → qtype → text / room / scene accuracy), those three beside each column."""
    keys = order({k for c in columns for k in scores.get(c, {}) if not k.startswith("category:")})
    # the release's own categories first, then each carried config's
    cats = sorted({k for c in columns for k in scores.get(c, {}) if k.startswith("category:")},
                  key=lambda k: (k.count(":"), k))
    lines = [f"**{title}**", ""] if title else []
    extra = ("text-only", "room", "scene") if baselines else ()
    lines += [
        "| Question type | " + " | ".join(" | ".join([f"{c} acc % (n)", *(f"{c} {b}" for b in extra)])
                                         for c in columns) + " |",
        "|---|" + "---:|" * (len(columns) * (1 + len(extra))),
    ]
    for k in [*keys, *cats]:
        cells = []
        for c in columns:
            m = scores.get(c, {}).get(k)
            cells.append(f"{pct(m, 'accuracy')} ({(m or {}).get('n', 0)})")
            if baselines:
                b = baselines.get(c, {}).get(k)
                cells += [pct(b, key) for key in ("text", "room", "scene")]
        name = "all " + k.removeprefix("category:").replace(":", " ") if k.startswith("category:") else k
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    text_rows = [(k, c) for k in keys for c in columns if "unigram_precision" in scores.get(c, {}).get(k, {})]
    if text_rows:
        lines += [
            "",
            "| Answers > 1 word | column | unigram P % | ROUGE-1 | ROUGE-2 | ROUGE-L | BLEU |",
            "|---|---|---:|---:|---:|---:|---:|",
        ]
        for k, c in text_rows:
            m = scores[c][k]
            lines.append(
                f"| {k} | {c} | {pct(m, 'unigram_precision')} | {pct(m, 'rouge1')} | "
                f"{pct(m, 'rouge2')} | {pct(m, 'rougeL')} | {pct(m, 'bleu')} |"
            )
    return "\n".join(lines) + "\n"
