"""Shard rows from generated questions: the episode's columns beside each :class:`QA`, the
question id, and the order rows are written in (question_id order)."""

from __future__ import annotations

from collections.abc import Iterable
from operator import attrgetter
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from qagen.plumbing.qtypes import spec
from qagen.plumbing.schema import QA_ARROW_SCHEMA
from qagen.sources.episode import Episode

from .questions import QA

EPISODE_COLUMNS = ("split", "episode_id", "task_path", "scene", "task_type")
episode_values = attrgetter(*EPISODE_COLUMNS)


def question_id(episode_id: str, qtype: str, k: int) -> str:
    return f"{episode_id}/{qtype}/{k:02d}"


def row_dict(ep: Episode, q: QA, k: int, evidence: Iterable[int] = ()) -> dict[str, Any]:
    """One question as a row (the columns of :data:`QA_ARROW_SCHEMA`), ``evidence`` its
    evidence states."""
    return {
        "question_id": question_id(ep.episode_id, q.qtype, k),
        **dict(zip(EPISODE_COLUMNS, episode_values(ep), strict=True)),
        "qtype": q.qtype,
        "category": spec(q.qtype).category,
        "question": q.question,
        "answer": q.answer,
        "choices": list(q.choices),
        "objects": list(q.objects),
        "high_idx": q.high_idx,
        "annotation_idx": q.annotation_idx,
        "evidence_states": list(evidence),
    }


def in_question_id_order(qas: list[tuple[int, QA]]) -> list[tuple[int, QA]]:
    """An episode's (k, QA), each qtype's with k ascending (as the generator gives them), in
    the order of their question ids: by qtype, then k as written (``…/100`` < ``…/11``)."""
    by: dict[str, list[tuple[int, QA]]] = {}
    for kq in qas:
        by.setdefault(kq[1].qtype, []).append(kq)
    out: list[tuple[int, QA]] = []
    for q in sorted(by):
        group = by[q]
        out += sorted(group, key=lambda kq: f"{kq[0]:02d}") if group[-1][0] >= 100 else group
    return out


def rows_batch(episodes: Iterable[tuple[Episode, list[tuple[int, QA]], list[tuple[int, ...]]]]
               ) -> pa.Table:
    """The rows of some episodes, each with its (k, QA) in question-id order and each
    question's evidence states.

    A row's question columns are its :class:`QA` (a tuple in column order); the episode's
    columns are one value per episode, repeated in Arrow, and the question id is joined in
    Arrow: a build makes half a million rows, and a Python dict or string per row would be
    most of its time."""
    eps: list[tuple] = []
    counts: list[int] = []
    ks: list[int] = []
    qas: list[QA] = []
    evidence: list[tuple[int, ...]] = []
    for ep, kqs, ev in episodes:
        eps.append(episode_values(ep))
        counts.append(len(kqs))
        ks += [k for k, _ in kqs]
        qas += [q for _, q in kqs]
        evidence += ev
    which = np.repeat(np.arange(len(eps), dtype=np.int64), counts)
    return with_episodes(eps, which, ks, qa_columns(qas, evidence))


def qa_columns(qas: list[QA], evidence: list[tuple[int, ...]]) -> dict[str, pa.Array]:
    """The question columns of rows (every column of :data:`QA_ARROW_SCHEMA` but the episode's and
    the question id): each :class:`QA`'s fields, its type's category and its evidence states."""
    qa_cols = list(zip(*qas, strict=True)) if qas else [()] * len(QA._fields)
    cols = {f: pa.array(v, QA_ARROW_SCHEMA.field(f).type) for f, v in zip(QA._fields, qa_cols, strict=True)}
    category = {q: spec(q).category for q in set(qa_cols[0])}
    cols["category"] = pa.array([category[q] for q in qa_cols[0]], pa.string())
    cols["evidence_states"] = pa.array(evidence, pa.list_(pa.int32()))
    return cols


def with_episodes(eps: list[tuple], which: np.ndarray, ks: Any, cols: dict[str, Any]) -> pa.Table:
    """Rows as a table of :data:`QA_ARROW_SCHEMA`: the question columns ``cols``
    (:func:`qa_columns`, arrays or a table's columns), each row's episode columns from ``eps``
    (per episode its values of :data:`EPISODE_COLUMNS`) at its index in ``which``, and its
    question id from its episode, type and number in ``ks``."""
    ep_cols = list(zip(*eps, strict=True)) if eps else [()] * len(EPISODE_COLUMNS)
    which = pa.array(which, pa.int64())
    out = {c: pa.array(v, pa.string()).take(which) for c, v in zip(EPISODE_COLUMNS, ep_cols, strict=True)}
    out.update(cols)
    k2 = pc.utf8_lpad(pc.cast(pa.array(ks, pa.int64()), pa.string()), width=2, padding="0")
    out["question_id"] = pc.binary_join_element_wise(out["episode_id"], out["qtype"], k2, "/")
    return pa.table([out[f.name] for f in QA_ARROW_SCHEMA], schema=QA_ARROW_SCHEMA)


def sort_by_question_id(t: pa.Table) -> pa.Table:
    """``t`` in question_id order. Rows of episodes in id order already are, unless one id
    is another's prefix ("a" < "a-b", but "a-b/…" < "a/…"): then the table is sorted."""
    qid = t.column("question_id")
    if t.num_rows > 1 and pc.any(pc.less(qid.slice(1), qid.slice(0, t.num_rows - 1))).as_py():
        # Arrow sorts strings by UTF-8 bytes, the same order as Python's str sort.
        t = t.take(pc.sort_indices(t, [("question_id", "ascending")]))
    return t


__all__ = ["EPISODE_COLUMNS", "episode_values", "in_question_id_order", "qa_columns", "question_id",
           "row_dict", "rows_batch", "sort_by_question_id", "with_episodes"]
