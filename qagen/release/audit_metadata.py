"""Metadata baselines: how well does each column beside the question answer it?

A question row carries more than the model's inputs. Each column is turned into one or more
*rules* (a key per row: its value, whether it is set, how many of the question's words it shares,
which option it matches), and each rule into two baselines fitted on train: the majority answer
per key, and per (key, question) falling back to the key's. Either/or types learn the answer's
position (first or second option) instead of the answer, so a key that points at one option
shows up.

Two kinds of column:

- *allowed*: a model may read them beside the question — the trailing index ``k`` of
  ``question_id`` (``{episode_id}/{qtype}/{k:02d}``), ``split`` and ``episode_id``. Their baselines
  must meet the audit's targets.
- *protocol*: what only the release's other question rows tell — how many rows of the type the
  episode has (``n``, and ``k`` read against it). A question is posed alone (the tracks' inputs are
  one question row and its episode's rows), so these are reported: they measure what a model that
  read the whole file would gain (``n`` follows the plan's length).
- *annotation*: answer- or plan-derived (``task_path``, ``scene``, ``task_type``, ``category``,
  ``objects``, ``high_idx``, ``annotation_idx``, ``evidence_states``), for analysis only; their
  baselines are reported so a reader sees why a model must not get them.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

ALLOWED = ("question_index", "split", "episode_id")
PROTOCOL = ("type_rows_in_episode",)
ANNOTATIONS = ("task_path", "scene", "task_type", "category", "objects", "high_idx", "annotation_idx",
               "evidence_states")
METADATA_COLUMNS = ALLOWED + PROTOCOL + ANNOTATIONS
# What the panel reads of a split (beside the audit's own columns), where the release has it.
READ_COLUMNS = ("question_id", "split", "episode_id", "task_path", "task_type", "category", "objects",
                "high_idx", "annotation_idx", "evidence_states")
# Train rows a key of an allowed column needs before its baseline answers by it (else it answers as
# without the key): whether a key carries information is the question there, and a key seen once or
# twice tells only noise (a seeded, answer-blind k reached 0.45 to 0.58 on valid_unseen's 336 order
# yes/no rows over eight seeds without it). Annotation columns are fitted on every key: their panel
# shows the most a model reading them could take.
MIN_SUPPORT = 10
_STOP = frozenset("a an the did you do of to in on or and which what how many had before after first "
                  "then is it".split())
_WORD = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")


def _word_set(text: str) -> frozenset[str]:
    return frozenset(w.lower() for w in _WORD.findall(text)) - _STOP


# A panel asks it of the same questions and choices over and over (the episodes config's states,
# each asked once, go uncached: they would fill the cache and evict those).
_words = lru_cache(maxsize=1 << 18)(_word_set)


def words(text: str) -> frozenset[str]:
    """Lower-case words of any text, CamelCase and snake_case split ("BathtubBasin" → bathtub, basin)."""
    return _words(str(text))


def _match(col_words: list[frozenset[str]], df: pd.DataFrame, kind: str,
           question_words: list[frozenset[str]] | None) -> list:
    """Rule key: for either/or, which option shares more words with the column; else how many of
    the question's words (``question_words``, per row of ``df``) it shares (at most 3)."""
    if kind == "either_or":
        out = []
        for w, c in zip(col_words, df["choices"], strict=True):
            a = len(w & words(c[0])) if len(c) else 0
            b = len(w & words(c[1])) if len(c) > 1 else 0
            out.append("first" if a > b else "second" if b > a else "tie")
        return out
    return [min(len(w & q), 3) for w, q in zip(col_words, question_words, strict=True)]


def _hashable(keys: list) -> list:
    return [tuple(k) if isinstance(k, list | np.ndarray) else k for k in keys]


def _rules(column: str, df: pd.DataFrame, kind: str, state_words: Callable | None,
           question_words: list[frozenset[str]] | None = None) -> dict[str, list]:
    """Rule name → key per row of ``df`` for one column (no rule: the release lacks the column);
    ``question_words``: the words of each row's question (needed unless either/or)."""
    if column in ("question_index", "type_rows_in_episode"):
        k = [int(str(q).rsplit("/", 1)[-1]) if str(q).rsplit("/", 1)[-1].isdigit() else -1
             for q in df["question_id"].tolist()]
        if column == "question_index":
            return {"k": k}
        n = df.groupby(["episode_id", "qtype"])["qtype"].transform("size").tolist()
        return {"n": n, "k of n": list(zip(k, n, strict=True)),
                "k is last": [a == b - 1 for a, b in zip(k, n, strict=True)]}
    if column not in df:
        return {}
    values = df[column].tolist()
    listed = column in ("objects", "evidence_states")
    if listed:
        values = [tuple(v) if v is not None else () for v in values]
    # a key must be hashable (the other rules' keys are numbers, booleans and tuples)
    rules: dict[str, list] = {"value": values if listed else _hashable(values)}
    if column in ("high_idx", "annotation_idx"):
        rules[">= 0"] = [v >= 0 for v in values]
    if column == "evidence_states":
        rules = {"non-empty": [len(v) > 0 for v in values], "length": [min(len(v), 10) for v in values]}
        if state_words is not None:
            rules["states' words match"] = _match(
                [state_words(e, v) for e, v in zip(df["episode_id"], values, strict=True)], df, kind,
                question_words)
    if column in ("task_path", "task_type", "objects"):
        rules["words match"] = _match([words(" ".join(v) if isinstance(v, tuple) else v) for v in values],
                                      df, kind, question_words)
    return rules


def _labels(df: pd.DataFrame, kind: str) -> np.ndarray:
    answers = df["answer"].to_numpy(dtype=object)
    if kind != "either_or":
        return answers
    first = np.array([c[0] if len(c) else "" for c in df["choices"]], dtype=object)
    return np.where(answers == first, "first", "second").astype(object)


class _Labels:
    """Train labels as codes, each code's label, and its rank in string order (a tie's winner)."""

    def __init__(self, labels: np.ndarray):
        self.codes, self.values = pd.factorize(np.fromiter(labels, dtype=object, count=len(labels)),
                                               use_na_sentinel=False)
        by_text = sorted(range(len(self.values)), key=lambda i: str(self.values[i]))
        self.rank = np.empty(len(self.values), np.int64)
        self.rank[by_text] = np.arange(len(self.values))


def _codes(values: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Codes of ``values`` (equal values, equal codes), the distinct values, and where a value is
    None. NaN is missing (code -1); None is a value (the last code), which a caller may drop."""
    codes, uniques = pd.factorize(_objects(values))
    none = np.fromiter((v is None for v in values), dtype=bool, count=len(values))
    codes[none] = len(uniques)
    return codes, uniques, none


def _objects(values: list) -> np.ndarray:
    return np.fromiter(values, dtype=object, count=len(values))  # a tuple stays one item


def _codes_in(uniques: np.ndarray, values: list | np.ndarray) -> np.ndarray:
    """Each value's code among ``uniques`` (as ``_codes`` gave them, None the code after them), -1
    for a value not among them."""
    vals = values if isinstance(values, np.ndarray) else _objects(values)
    codes = pd.factorize(np.concatenate([uniques, vals]))[0][len(uniques):]
    codes[codes >= len(uniques)] = -1
    if vals.dtype == object:
        codes[np.fromiter((v is None for v in vals), dtype=bool, count=len(vals))] = len(uniques)
    return codes


def _best(codes: np.ndarray, labels: _Labels, support: int) -> np.ndarray:
    """Per code: the code of its majority label (ties: the label first in string order), or -1 for
    a code with fewer than ``support`` rows; ``codes`` < 0 count for nothing."""
    n_codes = int(codes.max()) + 1 if len(codes) else 0
    ok = codes >= 0
    c, lab = codes[ok], labels.codes[ok]
    pairs, count = np.unique(c * len(labels.values) + lab, return_counts=True)
    pc, pl = pairs // max(1, len(labels.values)), pairs % max(1, len(labels.values))
    order = np.lexsort((labels.rank[pl], -count, pc))
    first = order[np.r_[True, pc[order][1:] != pc[order][:-1]]] if len(order) else order
    best = np.full(n_codes, -1, np.int64)
    best[pc[first]] = pl[first]
    best[np.bincount(c, minlength=n_codes) < support] = -1
    return best


def majority(keys: list, labels: np.ndarray, support: int = 1) -> dict:
    """Key → its majority train label (ties: the label first in string order), for keys with at
    least ``support`` train rows; a missing key (None, NaN) has none."""
    lab = _Labels(labels)
    codes, uniques, none = _codes(keys)
    best = _best(np.where(none, -1, codes), lab, support)
    return {uniques[c]: lab.values[b] for c, b in enumerate(best.tolist()) if b >= 0}


class _Rule(NamedTuple):
    """A rule fitted on train: its distinct keys and each one's majority label code, and the same
    of its (key, question) pairs (coded as key code × width + question code)."""

    keys: np.ndarray
    best: np.ndarray
    pairs: np.ndarray
    best_q: np.ndarray


def _pairs(key_codes: np.ndarray, q_codes: np.ndarray, width: int) -> np.ndarray:
    """Each row's (key, question) as one integer, -1 where either is missing. None is a key there
    (a tuple holding it is no missing value)."""
    return np.where((key_codes >= 0) & (q_codes >= 0), key_codes * width + q_codes, -1)


def _question_words(fit: dict[str, Any], q_codes: np.ndarray, questions: list) -> list[frozenset[str]]:
    """Each question's words, a distinct question's taken once (``fit``'s)."""
    return [fit["q_words"][c] if c >= 0 else _word_set(str(q))
            for c, q in zip(q_codes.tolist(), questions, strict=True)]


def _fit_rule(keys: list, fit: dict[str, Any], support: int) -> _Rule:
    """One rule's keys (a key per train row) fitted: ``fit`` holds the train labels and questions."""
    kc, uniques, none = _codes(keys)
    best = _best(np.where(none, -1, kc), fit["labels"], support)
    pair = _pairs(kc, fit["q_codes"], fit["width"])
    pair_codes, pairs = pd.factorize(pair)
    pair_codes[pair < 0] = -1
    return _Rule(uniques, best, pairs, _best(pair_codes, fit["labels"], support))


def _predict(rule: _Rule, ev_keys: list, q_codes: np.ndarray, width: int, values: np.ndarray, fallback: Any
             ) -> tuple[np.ndarray, np.ndarray]:
    """A fitted rule's two baselines on eval rows: the majority train label of each row's key
    (else ``fallback``), and that of its (key, question) (else the first). ``q_codes``: the rows'
    questions' codes among the train's; ``values``: the labels by code, the fallback last."""

    def lookup(best: np.ndarray, codes: np.ndarray, otherwise: np.ndarray) -> np.ndarray:
        got = np.full(len(codes), -1, np.int64)
        known = (codes >= 0) & (codes < len(best))
        got[known] = best[codes[known]]
        return np.where(got >= 0, values[got], otherwise)

    kc = _codes_in(rule.keys, ev_keys)
    pred = lookup(rule.best, np.where(kc == len(rule.keys), -1, kc), np.full(len(kc), fallback, dtype=object))
    pair = _pairs(kc, q_codes, width)
    pair_codes = _codes_in(rule.pairs, pair)
    pair_codes[pair < 0] = -1
    return pred, lookup(rule.best_q, pair_codes, pred)


def metadata_fit(kind: str, train: pd.DataFrame, state_words: Callable | None = None) -> dict[str, Any]:
    """What :func:`metadata_score` needs of one qtype's ``train`` rows: every column's rules fitted
    (``state_words``: of the train split's states, for the either/or types' evidence rule)."""
    train_labels = _labels(train, kind)
    labels = _Labels(train_labels)
    train_q = train["question"].tolist()
    q_codes, q_values, _ = _codes(train_q)
    fit: dict[str, Any] = {
        "kind": kind, "labels": labels, "q_values": q_values, "q_codes": q_codes, "width": len(q_values) + 1,
        "fallback": majority([0] * len(train), train_labels)[0] if kind == "either_or" else None,
        "rules": {},
    }
    train_qw = None
    if kind != "either_or":
        # Each distinct question's words once, outside the words cache: a question is seldom asked
        # by another type, and a type's questions would fill the cache with what no later type reads.
        fit["q_words"] = [_word_set(str(q)) for q in [*q_values, None]]
        train_qw = _question_words(fit, q_codes, train_q)
    for column in METADATA_COLUMNS:
        support = MIN_SUPPORT if column in ALLOWED else 1
        fit["rules"][column] = {name: _fit_rule(keys, fit, support) for name, keys in
                                _rules(column, train, kind, state_words, train_qw).items()}
    return fit


def metadata_score(fit: dict[str, Any], rows: pd.DataFrame, prior: str,
                   state_words: Callable | None = None) -> dict[str, dict[str, Any]]:
    """Per column: every fitted rule's two baselines' accuracy on ``rows`` (of the fit's qtype), the
    best, and whether a model may read the column. ``state_words``: of the rows' split's states
    (None: the evidence rule that reads them is not scored)."""
    kind = fit["kind"]
    answers = rows["answer"].to_numpy(dtype=object)
    first = np.array([c[0] if len(c) else "" for c in rows["choices"]], dtype=object)
    second = np.array([c[1] if len(c) > 1 else "" for c in rows["choices"]], dtype=object)
    fallback = prior if kind != "either_or" else fit["fallback"]
    values = np.append(fit["labels"].values.astype(object), np.array([fallback], dtype=object))
    rows_q = rows["question"].tolist()
    q_codes = _codes_in(fit["q_values"], rows_q)
    rows_qw = None
    if kind != "either_or":
        rows_qw = _question_words(fit, q_codes, rows_q)
    out: dict[str, dict[str, Any]] = {}
    for column in METADATA_COLUMNS:
        ev_rules = _rules(column, rows, kind, state_words, rows_qw)
        acc: dict[str, float] = {}
        for name, rule in fit["rules"][column].items():
            if name not in ev_rules:  # the evidence rule of states' words, without the eval's states
                continue
            pred, pred_q = _predict(rule, ev_rules[name], q_codes, fit["width"], values, fallback)
            for label, p in ((name, pred), (f"{name} + question", pred_q)):
                if kind == "either_or":
                    p = np.where(p == "first", first, second)
                acc[label] = round(float(np.mean(p == answers)), 4)
        if not acc:
            continue
        best = max(acc, key=lambda b: (acc[b], b))
        out[column] = {"allowed": column in ALLOWED, "accuracy": acc, "best": acc[best], "best_rule": best}
    return out


def metadata_panel(kind: str, train: pd.DataFrame, rows: pd.DataFrame, prior: str,
                   state_words: dict[str, Callable] | None = None) -> dict[str, dict[str, Any]]:
    """:func:`metadata_score` of ``rows`` by :func:`metadata_fit` of ``train`` (``state_words``: per
    side, ``train`` and ``eval``, the states' words; the evidence rule that reads them needs both)."""
    sw = state_words or {}
    both = sw.get("train") is not None and sw.get("eval") is not None
    return metadata_score(metadata_fit(kind, train, sw.get("train") if both else None), rows, prior,
                          sw.get("eval") if both else None)


def state_words_of(states: pa.Table) -> Callable[[str, tuple[int, ...]], frozenset[str]]:
    """A function (episode, state indices) → words of those states in the episodes config: the types
    seen there, the action and its targets."""
    # Each state's text, joined in Arrow (its words are those of its parts: no word spans a space; a
    # missing action reads "nan", as it did read through pandas). The words of each distinct text are
    # taken once and kept as a tuple of shared strings: a frozenset per state held some 200 MiB on the
    # train split.
    joined = [pc.binary_join(states.column(c), " ") for c in ("seen_types", "action_targets")]
    action = pc.fill_null(states.column("action").cast(pa.string()), "nan")
    text = pc.binary_join_element_wise(joined[0], action, joined[1], " ", null_handling="replace")
    distinct = pc.unique(text)
    vocab: dict[str, str] = {}
    words_of = [tuple(vocab.setdefault(w, w) for w in _word_set(t)) for t in distinct.to_pylist()]
    by: dict[str, dict[int, tuple[str, ...]]] = {}
    for e, k, i in zip(states.column("episode_id").to_pylist(), states.column("state_idx").to_pylist(),
                       pc.index_in(text, distinct).to_pylist(), strict=True):
        by.setdefault(e, {})[k] = words_of[i]

    def get(episode: str, idx: tuple[int, ...]) -> frozenset[str]:
        out: set[str] = set()
        of = by.get(episode, {})
        for k in idx:
            out.update(of.get(int(k), ()))
        return frozenset(out)

    return get
