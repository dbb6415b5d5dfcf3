"""The scene-balanced evaluation subset: valid_seen questions on which knowing the scene is no help.

Every valid_seen scene is also a train scene, and a model that remembers what each scene holds
answers many object questions without looking. Balancing against one chosen baseline only moves
the shortcut to the next one (AFLite's pitfall), so, as GQA balances answers against the
distribution a model could learn, the subset is balanced against every baseline the audit fits
on train at once: the text-only ones, the context ones (room type, scene) and the memory panel
(``qagen.release.audit_memory``: per scene and room type, the share of train episodes that surely
saw the type, the majority answer per scene + type, a logistic regression on scene and type).

Per object yes/no and either/or type, each valid_seen row gets a *signature*: for every baseline,
whether it says "yes" (either/or: the first option). Within each signature the subset keeps as
many "yes" as "no" answers (either/or: first as second), the larger side drawn by seed, so every
baseline's answer is constant where the answers are balanced: each scores exactly one half on the
subset, and so does any vote of them. Balancing per (scene, type) cell instead would also hold
for baselines not yet thought of, but keeps some 300 of 2,900 object rows of releases/v6.

Written to ``subsets/scene_balanced.json`` in the release: the question ids (sorted), the count
per type, and every baseline's accuracy on the subset beside the audit's targets.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from qagen.plumbing.fileio import write_json
from qagen.plumbing.qtypes import names

from .audit import BASELINES, TARGETS, _first, _fit, _second, kind, predict
from .audit_context import CONTEXT_TARGETS, ROOM_BASELINES, predict_context, with_rooms
from .audit_memory import MEMORY_BASELINES, predict_memory
from .audit_panels import SUBSET_SPLIT, Panels
from .stats import read_manifest, read_split

SUBSET_FILE = "subsets/scene_balanced.json"
SUBSET_NAME = SUBSET_SPLIT
_COLUMNS = ("question_id", "episode_id", "qtype", "question", "answer", "choices", "scene")


def _rows(release: Path, split: str, manifest: dict, qtypes: tuple[str, ...]) -> pd.DataFrame:
    df = read_split(release, split, _COLUMNS, manifest).to_pandas()
    return with_rooms(df[df["qtype"].isin(qtypes)].reset_index(drop=True), manifest.get("rooms"))


def predictions(q: str, fitted: dict, panel_fit: dict, rows: pd.DataFrame) -> dict[str, np.ndarray]:
    """Every baseline's answer per row: text-only, context and memory."""
    out = predict(q, fitted, rows) | predict_context(fitted["context"], rows, _first, _second)
    if "memory" in panel_fit:
        out |= {b: predict_memory(q, panel_fit["memory"], rows, b) for b in MEMORY_BASELINES}
    return out


def balance(positive: np.ndarray, signature: list[tuple], rng: np.random.Generator) -> np.ndarray:
    """Row indices (sorted) keeping, per signature, as many positive as negative rows; the larger
    side is drawn by ``rng``, signatures in sorted order so the draw is reproducible."""
    by: dict[tuple, list[int]] = {}
    for i, s in enumerate(signature):
        by.setdefault(s, []).append(i)
    keep: list[int] = []
    for s in sorted(by):
        idx = np.array(by[s])
        pos, neg = idx[positive[idx]], idx[~positive[idx]]
        n = min(len(pos), len(neg))
        for side in (pos, neg):
            keep += (rng.choice(side, size=n, replace=False) if len(side) > n else side).tolist()
    return np.array(sorted(keep), dtype=int)


def scene_balanced(release: str | os.PathLike, *, seed: int = 0, split: str = "valid_seen") -> dict[str, Any]:
    """The subset of ``split`` (question ids and per type its size and baselines): for each
    object yes/no and either/or type, rows balanced within every signature of the baselines'
    answers, drawn with ``numpy.random.default_rng([seed, i])`` (i: the type's place in the
    contract) in question_id order."""
    release = Path(release)
    manifest = read_manifest(release)
    qtypes = tuple(q for q in names(category="object") if kind(q) in TARGETS)
    train = _rows(release, "train", manifest, qtypes)
    rows = _rows(release, split, manifest, qtypes)
    panels = Panels(release, manifest, train, "train")
    ids: list[str] = []
    per: dict[str, Any] = {}
    for i, q in enumerate(qtypes):
        ev = rows[rows["qtype"] == q].sort_values("question_id").reset_index(drop=True)
        tr = train[train["qtype"] == q]
        if ev.empty or tr.empty:
            continue
        fitted, panel_fit = _fit(q, tr), panels.fit(q, kind(q), tr)
        preds = predictions(q, fitted, panel_fit, ev)
        yes = "yes" if kind(q) == "yes_no" else None
        ref = np.array(["yes"] * len(ev), dtype=object) if yes else _first(ev["choices"])
        positive = ev["answer"].to_numpy(dtype=object) == ref
        signature = list(zip(*(preds[b] == ref for b in sorted(preds)), strict=True))
        keep = balance(positive, signature, np.random.default_rng([seed, i]))
        sub = ev.iloc[keep].reset_index(drop=True)
        if sub.empty:
            continue
        answers = sub["answer"].to_numpy(dtype=object)
        acc = {b: round(float(np.mean(p[keep] == answers)), 4) for b, p in sorted(preds.items())}
        per[q] = {
            "rows": len(sub),
            "of": len(ev),
            "accuracy": acc,
            "best": max(acc.values()),
            "target": TARGETS[kind(q)],
            # The audit's panels, each at its best on the subset (the card's table reads these).
            "text_best": max(acc[b] for b in BASELINES if b in acc),
            "room_best": max(acc[b] for b in ROOM_BASELINES if b in acc),
            "memory_best": max((acc[b] for b in MEMORY_BASELINES if b in acc), default=None),
            "text_target": TARGETS[kind(q)],
            "room_target": CONTEXT_TARGETS[kind(q)],
        }
        ids += sub["question_id"].tolist()
    return {
        "name": SUBSET_NAME,
        "split": split,
        "seed": seed,
        "rule": "per object yes/no and either/or type: within each signature of the train-fitted "
                "baselines' answers (text-only, context and memory), as many yes as no answers (either/or: "
                "first as second option)",
        "qtypes": per,
        "rows": len(ids),
        "question_ids": sorted(ids),
    }


def write_subset(release: str | os.PathLike, *, seed: int = 0) -> Path:
    """Write ``<release>/subsets/scene_balanced.json``; return its path."""
    path = Path(release) / SUBSET_FILE
    write_json(path, scene_balanced(release, seed=seed))
    return path


__all__ = ["SUBSET_FILE", "SUBSET_NAME", "scene_balanced", "write_subset"]
