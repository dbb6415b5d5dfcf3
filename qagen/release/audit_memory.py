"""Memory baselines: what a model that remembers the train episodes' rooms and scenes answers.

Every valid_seen scene is a train scene, and any frame shows the room type, so a model can learn
which object types a scene (or a kind of room) holds and answer an object question without
watching the episode. These baselines are fitted on the train split's *episodes* config (one row
per replay state, with the types surely seen in it) and know, per question, only the scene, its
room type and the object types the question's words name:

1. ``room_share`` — the share of the room type's train episodes that surely saw the type;
2. ``scene_share`` — the same per scene (a scene not in train: its room type's share);
3. ``scene_type_majority`` — the majority train answer of the qtype per (scene, named types)
   (not in train: ``scene_share``'s answer);
4. ``memory_logreg`` — a logistic regression from scene, room type and type one-hots to
   "surely seen", fitted on every (train episode, type) pair.

A share (or the regression's probability) answers by the type's answer kind: yes/no and counts,
the majority train answer of the share's bin (so "seen in most of the scene's episodes" learns
"yes" where that is what the type asks, and whatever it tells where it asks something else, as
"did you clean the plate?" does); either/or, the option with the larger share (ties: the first);
an object answer (take_out), the train answer to the same question whose type has the largest
share. ``room_share`` and, on a split without train scenes, every baseline are *room*
memory; the others are *scene* memory.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from qagen.plumbing.text import words_of_type

from .audit_metadata import majority
from .stats import ReleaseError

MEMORY_BASELINES = ("room_share", "scene_share", "scene_type_majority", "memory_logreg")
SCENE_MEMORY = ("scene_share", "scene_type_majority", "memory_logreg")
MEMORY_TITLES = {
    "room_share": "room share",
    "scene_share": "scene share",
    "scene_type_majority": "scene + type majority",
    "memory_logreg": "memory LR",
}
_BINS = np.array([0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0])


def episode_seen(release: Path, manifest: dict, split: str) -> dict[str, frozenset[str]]:
    """Per episode of ``split`` the types surely seen in some state (the episodes config)."""
    paths = [release / s["path"] for s in manifest.get("episode_shards", []) if s.get("split") == split]
    if not paths:
        raise ReleaseError(f"{release / 'manifest.json'}: episode_shards: none for split {split!r}")
    t = pa.concat_tables([pq.read_table(p, columns=["episode_id", "seen_types"]) for p in sorted(paths)])
    episodes, types = t.column("episode_id").combine_chunks(), t.column("seen_types").combine_chunks()
    # The distinct (episode, type) pairs in Arrow: a Python string per listed type would be some
    # millions of objects on the train split.
    pairs = pa.table({"e": episodes.take(pc.list_parent_indices(types)), "t": pc.list_flatten(types)})
    pairs = pairs.group_by(["e", "t"], use_threads=False).aggregate([])
    seen: dict[str, set[str]] = {e: set() for e in pc.unique(episodes).to_pylist()}
    for e, ty in zip(pairs.column("e").to_pylist(), pairs.column("t").to_pylist(), strict=True):
        seen[e].add(ty)
    return {e: frozenset(v) for e, v in seen.items()}


class TypeWords:
    """Finds the object types a question's (or an option's) words name: longest words first, so
    "butter knife" is a butter knife and not a knife."""

    def __init__(self, types: Iterable[str]):
        by: dict[str, str] = {}
        for t in sorted(types):
            by.setdefault(words_of_type(t), t)
        self.words = sorted(by, key=lambda w: (-len(w), w))
        self.type_of = by
        self._re = re.compile(r"\b(" + "|".join(map(re.escape, self.words)) + r")s?\b") if by else None

    def named(self, text: str) -> tuple[str, ...]:
        if self._re is None:
            return ()
        return tuple(self.type_of[m.group(1)] for m in self._re.finditer(text))

    def first(self, text: str) -> str | None:
        got = self.named(text)
        return got[0] if got else None


class Memory:
    """What the train episodes say about each (scene, type) and (room, type)."""

    def __init__(self, seen: dict[str, frozenset[str]], scene_of: dict[str, str], room_of: dict[str, int]):
        eps = [e for e in sorted(seen) if e in scene_of]
        types = sorted({t for e in eps for t in seen[e]})
        self.types = types
        scene_n: dict[str, int] = {}
        room_n: dict[int, int] = {}
        scene_hit: dict[tuple[str, str], int] = {}
        room_hit: dict[tuple[int, str], int] = {}
        for e in eps:
            s = scene_of[e]
            r = room_of[s]
            scene_n[s] = scene_n.get(s, 0) + 1
            room_n[r] = room_n.get(r, 0) + 1
            for t in seen[e]:
                scene_hit[(s, t)] = scene_hit.get((s, t), 0) + 1
                room_hit[(r, t)] = room_hit.get((r, t), 0) + 1
        self.scene_n, self.room_n = scene_n, room_n
        self.scene = {k: v / scene_n[k[0]] for k, v in scene_hit.items()}
        self.room = {k: v / room_n[k[0]] for k, v in room_hit.items()}
        self._fit_logreg(scene_hit, scene_n, room_of, types)

    def _fit_logreg(self, hit, n, room_of, types) -> None:
        # One row per (scene, type) cell and label, weighted by its episodes: the same fit as one
        # row per (episode, type) pair, some hundred times smaller.
        from scipy import sparse
        from sklearn.linear_model import LogisticRegression

        scenes = sorted(n)
        rooms = sorted({room_of[s] for s in scenes})
        self._col = {("s", s): i for i, s in enumerate(scenes)}
        self._col |= {("r", r): len(self._col) + i for i, r in enumerate(rooms)}
        self._col |= {("t", t): len(self._col) + i for i, t in enumerate(types)}
        rows, cols, y, w = [], [], [], []
        i = 0
        for s in scenes:
            for t in types:
                h = hit.get((s, t), 0)
                for label, weight in ((1, h), (0, n[s] - h)):
                    if weight:
                        rows += [i] * 3
                        cols += [self._col[("s", s)], self._col[("r", room_of[s])], self._col[("t", t)]]
                        y.append(label)
                        w.append(weight)
                        i += 1
        x = sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(i, len(self._col)))
        self._lr = LogisticRegression(C=1.0, solver="liblinear", max_iter=1000, random_state=0)
        self._lr.fit(x, np.array(y), sample_weight=np.array(w, dtype=float))

    def share(self, how: str, scene: str, room: int, t: str | None) -> float:
        if t is None:
            return 0.0
        if how == "room_share" or (how == "scene_share" and scene not in self.scene_n):
            return self.room.get((room, t), 0.0)
        if how == "scene_share":
            return self.scene.get((scene, t), 0.0)
        return float(self.logreg([(scene, room, t)])[0])

    def logreg(self, cells: list[tuple[str, int, str]]) -> np.ndarray:
        from scipy import sparse

        rows, cols = [], []
        for i, (s, r, t) in enumerate(cells):
            for key in (("s", s), ("r", r), ("t", t)):
                if key in self._col:  # a scene or type never in train adds nothing
                    rows.append(i)
                    cols.append(self._col[key])
        x = sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(cells), len(self._col)))
        return self._lr.predict_proba(x)[:, 1]


def _bin(share: float) -> int:
    return int(np.searchsorted(_BINS, share, side="left"))


def _mode(values: Iterable[str]) -> str:
    vc = pd.Series(list(values), dtype=object).value_counts()
    return str(min(vc.index[vc == vc.max()]))


def _shares(memory: Memory, how: str, rows: pd.DataFrame, types: list[str | None]) -> np.ndarray:
    if how == "memory_logreg":
        known = [(s, int(r), t) for s, r, t in zip(rows["scene"], rows["room"], types, strict=True)]
        probs = memory.logreg([(s, r, t or "") for s, r, t in known])
        return np.where([t is None for t in types], 0.0, probs)
    return np.array([memory.share(how, s, int(r), t)
                     for s, r, t in zip(rows["scene"], rows["room"], types, strict=True)])


def fit_memory(kind: str, train: pd.DataFrame, memory: Memory, words: TypeWords) -> dict[str, Any]:
    """What the memory baselines learn from one qtype's train question rows (with ``room``)."""
    fitted: dict[str, Any] = {"kind": kind, "memory": memory, "words": words,
                              "prior": _mode(train["answer"])}
    named = [words.named(q) for q in train["question"].tolist()]
    key = list(zip(train["scene"].tolist(), named, strict=True))
    answers = train["answer"].to_numpy(dtype=object)
    fitted["scene_type"] = majority(key, answers)
    # Per share bin, the majority train answer (counts, and yes/no types whose answer is not
    # whether the type was seen).
    fitted["bins"] = {}
    for how in MEMORY_BASELINES:
        if how == "scene_type_majority":
            continue
        sh = _shares(memory, how, train, [n[0] if n else None for n in named])
        fitted["bins"][how] = majority([_bin(x) for x in sh], answers)
    if kind == "other":  # answers per question text, and the type each answer names
        fitted["answers"] = train.groupby("question")["answer"].agg(lambda a: sorted(set(a))).to_dict()
        fitted["all_answers"] = sorted(set(train["answer"]))
        fitted["answer_type"] = {a: words.first(a) for a in fitted["all_answers"]}
    return fitted


def predict_memory(qtype: str, fitted: dict[str, Any], rows: pd.DataFrame, how: str) -> np.ndarray:
    kind, memory, words = fitted["kind"], fitted["memory"], fitted["words"]
    named = [words.named(q) for q in rows["question"]]
    if how == "scene_type_majority":
        fallback = predict_memory(qtype, fitted, rows, "scene_share")
        got = [fitted["scene_type"].get((s, n)) for s, n in zip(rows["scene"], named, strict=True)]
        return np.array([f if g is None else g for g, f in zip(got, fallback, strict=True)], dtype=object)
    if kind == "either_or":
        first = [c[0] if len(c) else "" for c in rows["choices"]]
        second = [c[1] if len(c) > 1 else "" for c in rows["choices"]]
        a = _shares(memory, how, rows, [words.first(o) for o in first])
        b = _shares(memory, how, rows, [words.first(o) for o in second])
        return np.where(b > a, second, first).astype(object)
    if kind == "other":
        out = []
        for q, s, r in zip(rows["question"], rows["scene"], rows["room"], strict=True):
            cands = fitted["answers"].get(q, fitted["all_answers"])
            scored = [(memory.share(how, s, int(r), fitted["answer_type"].get(c)), c) for c in cands]
            out.append(max(scored, key=lambda x: (x[0], [-ord(ch) for ch in x[1]]))[1])
        return np.array(out, dtype=object)
    sh = _shares(memory, how, rows, [n[0] if n else None for n in named])
    bins = fitted["bins"][how]
    return np.array([bins.get(_bin(x), fitted["prior"]) for x in sh], dtype=object)


def score_memory(qtype: str, fitted: dict[str, Any], rows: pd.DataFrame) -> dict[str, float]:
    answers = rows["answer"].to_numpy(dtype=object)
    return {how: round(float(np.mean(predict_memory(qtype, fitted, rows, how) == answers)), 4)
            for how in MEMORY_BASELINES}


# An action type whose question names the one object it asks about ("did you clean the plate?");
# its record lists no objects because the step, not the type, is what it asks.
_ALSO_OBJECT_QUESTIONS = ("object_state_yes_no",)


def asks_objects(qtype: str) -> bool:
    """Whether the memory panel scores the type: its question (or its answer) is about object
    types, so remembering what a scene holds can answer it."""
    from qagen.plumbing.qtypes import spec

    s = spec(qtype)
    return s.answers != "step" and (s.objects > 0 or qtype in _ALSO_OBJECT_QUESTIONS)
