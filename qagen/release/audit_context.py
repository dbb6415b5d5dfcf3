"""Context baselines: how well can a model answer knowing only *where* an episode happened?

Any frame shows the room type (``qagen.plumbing.rooms``: ``scene_num // 100``), and every valid_seen
scene is also a train scene, so a corpus whose answers follow from the place teaches a model
to recognise the room and ignore the episode. The text-only audit cannot see this. These
baselines are fitted on the train rows of one qtype and know the question, the room type and
the scene, never anything of the episode:

1. ``room_majority`` — the majority train answer of the exact question string in that room
   type; a question never asked in that room type falls back to what the question alone
   gives (the text audit's ``question_majority``: its majority over all rooms, else the
   qtype's most frequent answer);
2. ``scene_majority`` — the same per (scene, question); a scene or question not in train
   falls back to ``room_majority`` (so on valid_unseen, whose scenes are not train scenes, it
   is ``room_majority``);
3. ``room_bow_logreg`` — the text audit's TF-IDF + logistic regression, one model per room
   type (yes/no: to the answer; either/or: to the answer's position);
4. ``room_option_prior`` — either/or only: in the row's room type, the option that was the
   answer the larger share of the times it was offered in train (ties, and options never
   offered there: the first option).

Ties in a majority go to the smallest answer string, so every baseline is deterministic.
Targets (on every evaluation split): the best *room* baseline ≤ 0.60 on yes/no types and
≤ 0.65 on either/or types. The scene baseline on valid_seen is bounded by what the true
answers allow (a scene holds the same objects in every episode); it is reported against
0.70 and never fails the audit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from qagen.plumbing.rooms import room_type

from .audit_metadata import majority

CONTEXT_BASELINES = ("room_majority", "scene_majority", "room_bow_logreg", "room_option_prior")
ROOM_BASELINES = ("room_majority", "room_bow_logreg", "room_option_prior")
CONTEXT_TITLES = {
    "room_majority": "room majority",
    "scene_majority": "scene majority",
    "room_bow_logreg": "room BoW LR",
    "room_option_prior": "room option prior",
}
CONTEXT_WORDS = {
    "room_majority": "majority per room type + question",
    "scene_majority": "majority per scene + question",
    "room_bow_logreg": "bag-of-words logistic regression per room type",
    "room_option_prior": "option prior per room type",
}
CONTEXT_TARGETS = {"yes_no": 0.60, "either_or": 0.65}
SCENE_TARGET = {"split": "valid_seen", "target": 0.70}


def with_rooms(df: pd.DataFrame, named: dict[str, int] | None = None) -> pd.DataFrame:
    """``df`` plus a ``room`` column: the room type of ``scene``, as the manifest's ``rooms`` names
    it (``named``: a source's own scenes), else as its FloorPlanN number tells it."""
    named = named or {}
    rooms = {s: named[s] if s in named else room_type(s) for s in df["scene"].unique()}
    return df.assign(room=df["scene"].map(rooms).astype(int))


def _majority(train: pd.DataFrame, keys: list[str]) -> dict[tuple, str]:
    """Most frequent answer per key tuple; ties go to the smallest answer string."""
    rows = list(zip(*(train[k].tolist() for k in keys), strict=True))
    return majority(rows, train["answer"].to_numpy(dtype=object))


def _lookup(table: dict[tuple, str], rows: pd.DataFrame, keys: list[str], fallback: np.ndarray) -> np.ndarray:
    got = [table.get(k) for k in zip(*(rows[c] for c in keys), strict=True)]
    return np.array([f if g is None else g for g, f in zip(got, fallback, strict=True)], dtype=object)


def fit_context(
    kind: str, train: pd.DataFrame, prior: str, majority: dict[str, str], bow_model, first, second
) -> dict[str, Any]:
    """Everything the context baselines learn from one qtype's train rows (with ``room``).

    ``prior`` and ``majority`` (question → answer) are the text audit's, the fallback of a
    (room, question) pair not in train; ``bow_model`` is the text audit's BoW class and
    ``first`` / ``second`` its option getters, so the per-room models are exactly the
    text-only ones fitted on less data.
    """
    fitted: dict[str, Any] = {
        "kind": kind,
        "prior": prior,
        "question": majority,
        "room_q": _majority(train, ["room", "question"]),
        "scene_q": _majority(train, ["scene", "question"]),
    }
    if kind not in ("yes_no", "either_or"):
        return fitted
    fitted["bow"] = {}
    for room, part in train.groupby("room", sort=True):
        labels = part["answer"].to_numpy(dtype=object)
        if kind == "either_or":
            labels = np.where(labels == first(part["choices"]), "first", "second").astype(object)
        fitted["bow"][int(room)] = bow_model(part["question"].tolist(), labels)
    if kind == "either_or":
        offered: dict[tuple[int, str], int] = {}
        won: dict[tuple[int, str], int] = {}
        rooms = train["room"].to_numpy()
        answers = train["answer"].to_numpy(dtype=object)
        for r, a, opts in zip(rooms, answers, train["choices"], strict=True):
            for o in set(opts):
                offered[(int(r), o)] = offered.get((int(r), o), 0) + 1
            won[(int(r), a)] = won.get((int(r), a), 0) + 1
        fitted["option_rate"] = {k: won.get(k, 0) / v for k, v in offered.items()}
    return fitted


def majority_predictions(fitted: dict[str, Any], rows: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Per row of ``rows`` the answer of ``room_majority`` and of ``scene_majority``."""
    text = rows["question"].map(fitted["question"]).fillna(fitted["prior"]).to_numpy(dtype=object)
    room = _lookup(fitted["room_q"], rows, ["room", "question"], text)
    return room, _lookup(fitted["scene_q"], rows, ["scene", "question"], room)


def predict_context(fitted: dict[str, Any], rows: pd.DataFrame, first, second) -> dict[str, np.ndarray]:
    """Each context baseline's answer per row of ``rows`` (one qtype of one split, with ``room``)."""
    prior = np.array([fitted["prior"]] * len(rows), dtype=object)
    room, scene = majority_predictions(fitted, rows)
    out = {"room_majority": room, "scene_majority": scene}
    if "bow" in fitted:
        pred = prior.copy()
        for r, idx in rows.groupby("room", sort=True).indices.items():
            model = fitted["bow"].get(int(r))
            if model is not None:
                pred[idx] = model.predict(rows["question"].iloc[idx].tolist())
        if fitted["kind"] == "either_or":
            pred = np.where(pred == "first", first(rows["choices"]), second(rows["choices"]))
        out["room_bow_logreg"] = np.asarray(pred, dtype=object)
    if "option_rate" in fitted:
        rate = fitted["option_rate"]
        a, b = first(rows["choices"]), second(rows["choices"])
        r = rows["room"].to_numpy()
        ra = np.array([rate.get((int(x), o), 0.0) for x, o in zip(r, a, strict=True)])
        rb = np.array([rate.get((int(x), o), 0.0) for x, o in zip(r, b, strict=True)])
        out["room_option_prior"] = np.where(rb > ra, b, a).astype(object)
    return out


def score_context(fitted: dict[str, Any], rows: pd.DataFrame, first, second) -> dict[str, float | None]:
    """Accuracy of each context baseline on ``rows`` (one qtype of one split, with ``room``)."""
    answers = rows["answer"].to_numpy(dtype=object)
    acc: dict[str, float | None] = dict.fromkeys(CONTEXT_BASELINES)
    for b, pred in predict_context(fitted, rows, first, second).items():
        acc[b] = float(np.mean(pred == answers))
    return {k: (None if v is None else round(v, 4)) for k, v in acc.items()}


def context_entry(kind: str, split: str, acc: dict[str, float | None]) -> dict[str, Any]:
    """The split's context block: accuracies, best overall, best room baseline and its target."""
    have = [b for b in CONTEXT_BASELINES if acc[b] is not None]
    best = max(have, key=lambda b: acc[b])
    room_best = max((b for b in have if b in ROOM_BASELINES), key=lambda b: acc[b])
    target = CONTEXT_TARGETS.get(kind)
    entry: dict[str, Any] = {
        "accuracy": acc,
        "best": acc[best],
        "best_baseline": best,
        "room_best": acc[room_best],
        "room_best_baseline": room_best,
        "target": target,
        "meets_target": None if target is None else acc[room_best] <= target,
    }
    if split == SCENE_TARGET["split"] and target is not None:
        entry["scene_meets_target"] = acc["scene_majority"] <= SCENE_TARGET["target"]
    return entry


def _f(v: float | None) -> str:
    return "–" if v is None else f"{v:.3f}"


def context_markdown(result: dict[str, Any], qtypes: list[str]) -> str:
    """Every context baseline per qtype and split, the best room baseline against its target."""
    names = result.get("context_baselines", list(CONTEXT_BASELINES))
    heads = ["qtype", "split", *[CONTEXT_TITLES[b] for b in names], "best room", "target", "verdict"]
    lines = ["| " + " | ".join(heads) + " |", "|---|---|" + "---:|" * (len(heads) - 3) + "---|"]
    for q in qtypes:
        e = result["qtypes"][q]
        for split in [s for s in result["eval_splits"] if s in e["splits"]]:
            c = e["splits"][split].get("context")
            if c is None:
                continue
            status = "" if c["meets_target"] is None else ("ok" if c["meets_target"] else "**over**")
            cells = [q, split, *[_f(c["accuracy"][b]) for b in names], f"**{_f(c['room_best'])}**"]
            cells += ["–" if c["target"] is None else f"≤ {c['target']:.2f}", status]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def context_summary_markdown(result: dict[str, Any], qtypes: list[str]) -> str:
    """The README's short form: per yes/no and either/or type, the best context baseline per split."""
    splits = result["eval_splits"]
    lines = ["| qtype | " + " | ".join(f"{s}, best" for s in splits) + " |"]
    lines.append("| --- |" + " ---: |" * len(splits))
    for q in qtypes:
        e = result["qtypes"][q]
        if e["kind"] not in CONTEXT_TARGETS:
            continue
        cells = []
        for s in splits:
            c = e["splits"].get(s, {}).get("context")
            cells.append("–" if c is None else f"{c['best']:.3f} ({CONTEXT_WORDS[c['best_baseline']]})")
        lines.append(f"| {q} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def context_section(result: dict[str, Any], qtypes: list[str]) -> str:
    t = result["context_targets"]
    text = (
        "Context baselines, fitted on `train`, know the question and *where* the episode happened (room "
        "type = scene number // 100, and the scene), never what happened in it: the majority answer per "
        "(room type, question) and per (scene, question), a BoW logistic regression per room type, and, "
        f"for either/or, the option prior per room type. Targets: best room baseline ≤ {t['yes_no']:.2f} "
        f"(yes/no) and ≤ {t['either_or']:.2f} (either/or); the scene baseline on `{t['scene']['split']}` "
        f"(every such scene is also a train scene) is reported against {t['scene']['target']:.2f}.\n\n"
        + context_markdown(result, qtypes)
        + "\n\nBest context baseline per type:\n\n"
        + context_summary_markdown(result, qtypes)
    )
    cm = result.get("context_missed", [])
    if cm:
        text += "\n\nRoom baselines over their target: " + ", ".join(
            f"`{m['qtype']}` on `{m['split']}` ({m['best']:.3f})" for m in cm
        )
    return text
