"""Leakage audit: how well can a model answer the corpus's questions without looking?

Text-only baselines are fitted on the train split and scored per qtype on the evaluation
splits:

1. ``answer_prior`` — the most frequent answer of the qtype in train;
2. ``question_majority`` — the majority train answer of the exact question string (the prior
   for a question never seen in train);
3. ``bow_logreg`` — TF-IDF of word 1-2-grams + logistic regression from the question text to the
   answer (yes/no types) or to the answer's position among the two options (either/or types,
   so an option order that tracks the answer shows up);
4. ``option_frequency`` — either/or only: the option that is more often an answer in train
   (ties: the first option).

A corpus whose answers follow from the question alone teaches a model to ignore the episode.
Targets: best baseline ≤ 0.55 on every yes/no type and ≤ 0.60 on every either/or type, on
every evaluation split. A type the generator cannot bring under its target must say why in
``KNOWN_LIMITS``; the table and the dataset card print that reason.

Beside them, the context baselines of ``qagen.release.audit_context`` (fitted on the same train rows,
knowing the room type and scene besides the question) go into each split's ``context`` block,
with their own targets; a room baseline over its target fails the audit. The metadata and memory
panels of ``qagen.release.audit_panels`` (each column beside the question; what the train
episodes say each scene and room type holds) go into each split's ``metadata`` and ``memory``
blocks, and every target into ``verdicts``: one that must hold and is missed fails the audit.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

from qagen.plumbing.qtypes import names, order, spec

from .audit_context import (
    CONTEXT_BASELINES,
    CONTEXT_TARGETS,
    SCENE_TARGET,
    context_entry,
    context_section,
    fit_context,
    score_context,
)
from .audit_metadata import majority
from .audit_panels import SUBSET_SPLIT, Panels, panels_markdown, verdicts
from .audit_panels import target as panel_target
from .audit_rows import AuditError, frame_of, load_rows, questions_of, read_rows
from .configs import with_release_types
from .stats import read_manifest

BASELINES = ("answer_prior", "question_majority", "bow_logreg", "option_frequency")
BASELINE_TITLES = {
    "answer_prior": "answer prior",
    "question_majority": "question majority",
    "bow_logreg": "BoW LR",
    "option_frequency": "option freq.",
}
TARGETS = {"yes_no": 0.55, "either_or": 0.60}
# Counting (answers 0 to 3): at most 1.5 times chance; in the audit of a release that has such a type.
COUNT_TARGET = {"count": 0.375}
# qtype -> why the generator cannot reach the target for it (empty: every target is met).
KNOWN_LIMITS: dict[str, str] = {}
def kind(qtype: str) -> str:
    """Which baselines and target a type gets, from its record: its answer kind when that is
    yes/no or either/or, else "temporal" or "other" (no target)."""
    s = spec(qtype)
    if s.answers in ("yes_no", "either_or", "count"):
        return s.answers
    return "temporal" if s.category == "temporal" else "other"


def _mode(values: pd.Series) -> str:
    """Most frequent value; ties go to the smallest string so the result is deterministic."""
    vc = values.value_counts()
    return str(min(vc.index[vc == vc.max()]))


def _first(choices: pd.Series) -> np.ndarray:
    return np.array([c[0] if len(c) else "" for c in choices], dtype=object)


def _second(choices: pd.Series) -> np.ndarray:
    return np.array([c[1] if len(c) > 1 else "" for c in choices], dtype=object)


class _BowModel:
    """Word 1-2-gram TF-IDF + logistic regression, deterministic (liblinear, fixed random_state)."""

    def __init__(self, texts: Sequence[str], labels: np.ndarray):
        from sklearn.feature_extraction.text import TfidfVectorizer
        from sklearn.linear_model import LogisticRegression

        self.constant = labels[0] if len(set(labels)) == 1 else None
        if self.constant is None:
            # token_pattern keeps one-letter words ("a"): an article can be the leak.
            self.vec = TfidfVectorizer(ngram_range=(1, 2), token_pattern=r"(?u)\b\w+\b", sublinear_tf=True)
            x = self.vec.fit_transform(texts)
            # liblinear fits two classes only; a count's four take lbfgs (the nine keep liblinear)
            solver = "liblinear" if len(set(labels)) == 2 else "lbfgs"
            self.clf = LogisticRegression(C=1.0, solver=solver, max_iter=1000, random_state=0)
            self.clf.fit(x, labels)

    def predict(self, texts: Sequence[str]) -> np.ndarray:
        if self.constant is not None:
            return np.array([self.constant] * len(texts), dtype=object)
        return self.clf.predict(self.vec.transform(texts))


def _fit(qtype: str, train: pd.DataFrame) -> dict[str, Any]:
    """Everything the baselines learn from the train rows of one qtype."""
    k = kind(qtype)
    questions, answers = train["question"].tolist(), train["answer"].to_numpy(dtype=object)
    fitted: dict[str, Any] = {"prior": _mode(train["answer"]), "majority": majority(questions, answers)}
    if k in ("yes_no", "count"):
        fitted["bow"] = _BowModel(questions, answers)
    elif k == "either_or":
        is_first = np.where(answers == _first(train["choices"]), "first", "second")
        fitted["bow"] = _BowModel(questions, is_first.astype(object))
        fitted["answer_counts"] = train["answer"].value_counts().to_dict()
    fitted["context"] = fit_context(k, train, fitted["prior"], fitted["majority"], _BowModel, _first, _second)
    return fitted


def predict(qtype: str, fitted: dict[str, Any], rows: pd.DataFrame) -> dict[str, np.ndarray]:
    """Each text-only baseline's answer per row of ``rows`` (one qtype; a baseline the kind lacks: none)."""
    k = kind(qtype)
    prior = np.array([fitted["prior"]] * len(rows), dtype=object)
    out = {"answer_prior": prior,
           "question_majority": rows["question"].map(fitted["majority"]).fillna(fitted["prior"])
           .to_numpy(dtype=object)}
    if k in ("yes_no", "count"):
        out["bow_logreg"] = np.asarray(fitted["bow"].predict(rows["question"].tolist()), dtype=object)
    elif k == "either_or":
        first, second = _first(rows["choices"]), _second(rows["choices"])
        pos = fitted["bow"].predict(rows["question"].tolist())
        out["bow_logreg"] = np.where(pos == "first", first, second).astype(object)
        counts = fitted["answer_counts"]
        c1 = np.array([counts.get(a, 0) for a in first])
        c2 = np.array([counts.get(a, 0) for a in second])
        out["option_frequency"] = np.where(c2 > c1, second, first).astype(object)
    return out


def _score(qtype: str, fitted: dict[str, Any], rows: pd.DataFrame) -> dict[str, float | None]:
    answers = rows["answer"].to_numpy(dtype=object)
    acc: dict[str, float | None] = dict.fromkeys(BASELINES)
    for b, pred in predict(qtype, fitted, rows).items():
        acc[b] = float(np.mean(pred == answers))
    return {b: (None if v is None else round(v, 4)) for b, v in acc.items()}


def _chance(qtype: str, train: pd.DataFrame, rows: pd.DataFrame | None = None) -> float:
    """A uniform guess's accuracy: among the two answers (yes/no, either/or), the type's train answers,
    or for an object answer (``take_out``) among the answers train gives the row's own question
    (what came out of a fridge is food: a guess knows the container), averaged over ``rows``."""
    if kind(qtype) in ("yes_no", "either_or"):
        return 0.5
    overall = 1.0 / max(train["answer"].nunique(), 1)
    if spec(qtype).answers != "object" or rows is None or rows.empty:
        return round(overall, 4)
    per = train.groupby("question")["answer"].nunique()
    return round(float(np.mean([1.0 / per[q] if q in per.index else overall for q in rows["question"]])), 4)


@with_release_types
def audit(
    release: str | os.PathLike,
    train_split: str = "train",
    eval_splits: Sequence[str] = ("valid_seen", "valid_unseen"),
    progress: bool = False,
    workers: int | None = None,
) -> dict[str, Any]:
    """Fit the text-only baselines on ``train_split``; accuracy per qtype and evaluation split.
    The types are audited on the executor's ``workers`` (None: one per core; the same result for any)."""
    release = Path(release)
    manifest = read_manifest(release)
    for split in (train_split, *eval_splits):
        if split not in manifest["splits"]:
            raise AuditError(f"{release / 'manifest.json'}: splits: no split {split!r} to audit")
    train = read_rows(release, train_split, manifest)
    # Where each train episode happened (every room known, or the audit fails before fitting): the
    # distinct (episode, scene) pairs of the question rows, all that the panels ask of them.
    cols = [c for c in ("episode_id", "scene") if c in train.column_names]
    where = questions_of(train.select(["qtype", *cols])).group_by(cols, use_threads=False).aggregate([])
    where = frame_of(where, release, train_split, manifest)
    evals = {s: load_rows(release, s, manifest) for s in eval_splits}
    present = set(pc.unique(train.column("qtype")).to_pylist())
    qtypes = [q for q in names(question=True) if q in present]
    panels = Panels(release, manifest, where, train_split)
    del where
    subset = _subset_rows(release, evals)
    # Arrow's allocator keeps what it freed for its own reuse (the reads' decode buffers, a type's
    # slices); the Python objects fitted next cannot use it: hand it back, here and after each type.
    pa.default_memory_pool().release_unused()
    kinds = {kind(q) for q in qtypes}
    result: dict[str, Any] = {
        "generator_version": manifest.get("generator_version"),
        "train_split": train_split,
        "eval_splits": list(eval_splits),
        "baselines": list(BASELINES),
        "targets": dict(TARGETS) | {k: v for k, v in COUNT_TARGET.items() if k in kinds},
        "context_baselines": list(CONTEXT_BASELINES),
        "context_targets": {**CONTEXT_TARGETS, "scene": dict(SCENE_TARGET)},
        "qtypes": {},
    }
    from qagen.plumbing.executor import iter_items

    # the types on the workers (forked with the rows read), the most train rows first: none long left for last
    n_train = dict(Counter(train.column("qtype").to_pylist()))
    todo = sorted(qtypes, key=lambda q: -n_train.get(q, 0))
    work = {"train": train, "release": release, "train_split": train_split, "manifest": manifest,
            "evals": evals, "panels": panels, "subset": subset}
    try:
        done = dict(zip(todo, iter_items(_type_task, todo, workers=workers, desc="audit", progress=progress,
                                         chunksize=1, unit="question types", initializer=TASK.update,
                                         initargs=(work,)), strict=True))
    finally:
        TASK.clear()
    missed, context_missed, all_verdicts = [], [], []
    for q in qtypes:
        result["qtypes"][q], m, cm, v = done[q]
        missed += m
        context_missed += cm
        all_verdicts += v
    result["missed"] = missed
    result["context_missed"] = context_missed
    # Passed: every text target met or its miss explained (the card then says why), and every
    # room baseline under its target.
    result["verdicts"] = all_verdicts
    result["verdicts_passed"] = all(v["ok"] for v in all_verdicts if v["must_hold"])
    result["passed"] = (all(m["qtype"] in KNOWN_LIMITS for m in missed) and not context_missed
                        and result["verdicts_passed"])
    return result


TASK: dict[str, Any] = {}  # in a worker: what every type's audit reads (the rows, the panels, ...)


def _type_task(q: str) -> tuple[dict[str, Any], list, list, list]:
    """One type's entry of the audit, its misses, its context misses and its verdicts."""
    w, missed, context_missed, all_verdicts = TASK, [], [], []
    tr = frame_of(w["train"].filter(pc.equal(w["train"].column("qtype"), q)), w["release"], w["train_split"],
                  w["manifest"])
    entry = _audit_type(q, tr, w["evals"], w["panels"], w["subset"], missed, context_missed, all_verdicts)
    pa.default_memory_pool().release_unused()  # the type's slices: a worker's next type cannot use them
    return entry, missed, context_missed, all_verdicts


def _audit_type(q: str, tr: pd.DataFrame, evals: dict[str, pd.DataFrame], panels: Panels,
                subset: pd.DataFrame | None, missed: list, context_missed: list, all_verdicts: list
                ) -> dict[str, Any]:
    """One type's entry of the audit (``tr``: its train rows), its misses and verdicts appended to
    the lists given."""
    fitted = _fit(q, tr)
    fitted_panels = panels.fit(q, kind(q), tr)
    target = (TARGETS | COUNT_TARGET).get(kind(q))
    entry: dict[str, Any] = {
        "kind": kind(q),
        "chance": _chance(q, tr),
        "target": target,
        "train_rows": len(tr),
        "note": KNOWN_LIMITS.get(q),
        "panel_target": panel_target(kind(q), _chance(q, tr)),
        "splits": {},
    }
    for split, df in evals.items():
        rows = df[df["qtype"] == q]
        if rows.empty:
            continue
        acc = _score(q, fitted, rows)
        best_name = max((b for b in BASELINES if acc[b] is not None), key=lambda b: acc[b])
        ok = None if target is None else acc[best_name] <= target
        if ok is False:
            missed.append({"qtype": q, "split": split, "best": acc[best_name], "target": target})
        c = context_entry(kind(q), split, score_context(fitted["context"], rows, _first, _second))
        if c["meets_target"] is False:
            context_missed.append(
                {"qtype": q, "split": split, "best": c["room_best"], "target": c["target"]}
            )
        extra = panels.score(q, kind(q), fitted_panels, rows, split, fitted["prior"])
        scene_seen = bool(set(rows["scene"]) & panels.train_scenes)
        chance = _chance(q, tr, rows)
        all_verdicts += verdicts(q, kind(q), chance, split, acc, extra, scene_seen)
        entry["splits"][split] = {
            "rows": len(rows),
            "chance": chance,
            "accuracy": acc,
            "best": acc[best_name],
            "best_baseline": best_name,
            "meets_target": ok,
            "context": c,
            **extra,
        }
    sub = subset[subset["qtype"] == q] if subset is not None else None
    if sub is not None and len(sub) and "memory" in fitted_panels:
        extra = panels.score(q, kind(q), fitted_panels, sub, SUBSET_SPLIT, fitted["prior"], metadata=False)
        entry[SUBSET_SPLIT] = {"rows": len(sub), "memory": extra["memory"]}
        all_verdicts += verdicts(q, kind(q), entry["chance"], SUBSET_SPLIT, {}, extra, True)
    return entry


def _subset_rows(release: Path, evals: dict[str, pd.DataFrame]) -> pd.DataFrame | None:
    """The scene-balanced subset's rows (of the split it draws from), where the release has one."""
    from .subsets import read_subset, subset_names

    if SUBSET_SPLIT not in subset_names(release):
        return None
    ids = read_subset(release, SUBSET_SPLIT)
    for df in evals.values():
        if "question_id" in df:
            got = df[df["question_id"].isin(ids)]
            if len(got):
                return got.reset_index(drop=True)
    return None


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{v:.3f}"


def audit_markdown(result: dict[str, Any]) -> str:
    """The audit as a Markdown table (one row per qtype and evaluation split) plus notes."""
    heads = ["qtype", "split", "rows", "chance"] + [BASELINE_TITLES[b] for b in result["baselines"]]
    heads += ["best", "target", "verdict"]
    lines = ["| " + " | ".join(heads) + " |", "|---|---|" + "---:|" * (len(heads) - 3) + "---|"]
    notes = []
    # JSON written with sorted keys loses the order; put the contract's order back.
    qtypes = order(result["qtypes"])
    for q in qtypes:
        e = result["qtypes"][q]
        for split in [s for s in result["eval_splits"] if s in e["splits"]]:
            s = e["splits"][split]
            status = "" if s["meets_target"] is None else ("ok" if s["meets_target"] else "**over**")
            if s["meets_target"] is False and e["note"]:
                status += " (note)"
            cells = [q, split, f"{s['rows']:,}", _pct(e["chance"])]
            cells += [_pct(s["accuracy"][b]) for b in result["baselines"]]
            cells += [
                f"**{_pct(s['best'])}**",
                "–" if e["target"] is None else f"≤ {e['target']:.2f}",
                status,
            ]
            lines.append("| " + " | ".join(cells) + " |")
        if e["note"]:
            notes.append(f"- `{q}`: {e['note']}")
    out = "\n".join(lines)
    out += (
        f"\n\nBaselines fitted on `{result['train_split']}`, scored on "
        + ", ".join(f"`{s}`" for s in result["eval_splits"])
        + ". Temporal types are open-answer: their chance is 1 / distinct train answers, and they have no "
        "target: their answers follow the plans' structure (a *go to* step comes before most interactions), "
        "which a model can learn from text; the table shows how far that gets."
    )
    if notes:
        out += "\n\nWhy some types miss their target:\n" + "\n".join(notes)
    missed = [m for m in result["missed"] if m["qtype"] not in KNOWN_LIMITS]
    if missed:
        out += "\n\nUnexplained misses: " + ", ".join(f"`{m['qtype']}` on `{m['split']}`" for m in missed)
    out += "\n\n" + context_section(result, qtypes)
    if "verdicts" in result:
        out += "\n\n" + panels_markdown(result, qtypes)
    return out


def write_audit(
    release: str | os.PathLike,
    train_split: str = "train",
    eval_splits: Sequence[str] = ("valid_seen", "valid_unseen"),
    progress: bool = False,
    workers: int | None = None,
) -> dict[str, Any]:
    """Write ``<release>/audit.json`` and that of every config the release carries
    (``<release>/extended/audit.json``: its baselines, which the card's section on it and ``qagen
    score`` read); return the release's own result."""
    from qagen.plumbing.fileio import write_json
    from qagen.plumbing.releases import named_configs

    release = Path(release)
    result = audit(release, train_split, eval_splits, progress=progress, workers=workers)
    write_json(release / "audit.json", result)
    for entry in named_configs(read_manifest(release)).values():
        folder = release / Path(entry["path"]).parent
        write_json(folder / "audit.json", audit(folder, train_split, eval_splits, progress=progress,
                                                workers=workers))
    return result
