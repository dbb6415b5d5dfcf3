"""The audit's metadata and memory panels, and every target's verdict, in one list.

``qagen.release.audit`` fits the text-only and context baselines; this module adds, per qtype and
evaluation split, the metadata panel (``qagen.release.audit_metadata``: each column beside the
question) and the memory panel (``qagen.release.audit_memory``: what the train episodes say each
scene and room type holds), and the scene-balanced subset's memory panel where the release has
one. Each target becomes one verdict ``{qtype, split, panel, baseline, value, target, must_hold,
ok}``; the audit passes only when every verdict that must hold does.

Which targets must hold: every text-only baseline; every metadata baseline of a column a model
may read (``ALLOWED``); room memory on every split; scene memory on a split none of whose scenes
is a train scene, on the scene-balanced subset, and for ``seen_by`` on every split (its negatives
are drawn so the scene does not tell them). The other verdicts are reported: scene memory of
object questions on valid_seen (its scenes are train scenes, which hold the same objects in every
episode), and the annotation columns, which are not a model's input.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from .audit_memory import (
    MEMORY_BASELINES,
    MEMORY_TITLES,
    SCENE_MEMORY,
    Memory,
    TypeWords,
    asks_objects,
    episode_seen,
    fit_memory,
    score_memory,
)
from .audit_metadata import (
    ALLOWED,
    METADATA_COLUMNS,
    READ_COLUMNS,
    metadata_fit,
    metadata_score,
    state_words_of,
)
from .stats import ReleaseError, annotation_paths, shard_paths

TARGETS = {"yes_no": 0.55, "either_or": 0.60}
CHANCE_TIMES = 1.5  # any other answer kind: at most 1.5 times chance
# Scene memory must hold on every split for these types (their negatives are scene-neutral).
SCENE_NEUTRAL = ("seen_by",)
SUBSET_SPLIT = "scene_balanced"  # the subset's name (qagen.release.subset), its rows' split here


def target(kind: str, chance: float) -> float | None:
    if kind in TARGETS:
        return TARGETS[kind]
    return None if kind == "temporal" else round(CHANCE_TIMES * chance, 4)


def panel_columns(release: Path, split: str, manifest: dict) -> list[str]:
    """The columns the panels read beside the audit's, those the release has (older releases lack
    some): in every shard of the question rows, or of their annotations."""
    names = []
    for paths in (shard_paths(release, split, manifest), annotation_paths(release, split, manifest)):
        if paths:
            names.append(set.intersection(*(set(pq.read_schema(p).names) for p in paths)))
    return [c for c in READ_COLUMNS if any(c in n for n in names)]


def _states(release: Path, manifest: dict, split: str) -> pa.Table | None:
    paths = [release / s["path"] for s in manifest.get("episode_shards", []) if s.get("split") == split]
    if not paths:
        return None
    cols = ["episode_id", "state_idx", "seen_types", "action", "action_targets"]
    return pa.concat_tables([pq.read_table(p, columns=cols) for p in sorted(paths)])


class Panels:
    """Everything the panels fit on train, for one release folder."""

    def __init__(self, release: Path, manifest: dict, train: pd.DataFrame, train_split: str):
        self.release, self.manifest, self.train_split = release, manifest, train_split
        self.memory: Memory | None = None
        self._states: dict[str, Any] = {}
        try:
            seen = episode_seen(release, manifest, train_split)
        except ReleaseError:  # a release without the episodes config has no memory panel
            seen = None
        if seen is not None:
            self.memory = Memory(seen, dict(zip(train["episode_id"], train["scene"], strict=True)),
                                 dict(zip(train["scene"], train["room"], strict=True)))
            self.words = TypeWords(self.memory.types)
        self.train_scenes = frozenset(train["scene"])

    def state_words(self, split: str):
        if split not in self._states:
            st = _states(self.release, self.manifest, split)
            self._states[split] = None if st is None else state_words_of(st)
        return self._states[split]

    def fit(self, qtype: str, kind: str, train: pd.DataFrame) -> dict[str, Any]:
        """The panels fitted on a qtype's train rows, once for every split they score."""
        fitted: dict[str, Any] = {"metadata": metadata_fit(kind, train, self._words_of(kind, train,
                                                                                        self.train_split))}
        if self.memory is not None and asks_objects(qtype):
            fitted["memory"] = fit_memory(kind, train, self.memory, self.words)
        return fitted

    def _words_of(self, kind: str, rows: pd.DataFrame, split: str):
        """The split's states' words, where an either/or type's evidence rule reads them."""
        return self.state_words(split) if kind == "either_or" and "evidence_states" in rows else None

    def score(self, qtype: str, kind: str, fitted: dict, rows: pd.DataFrame, split: str, prior: str,
              metadata: bool = True) -> dict[str, Any]:
        """The panels on ``rows`` of ``split`` (``metadata`` False: the memory panel alone)."""
        out: dict[str, Any] = {}
        if metadata:
            sw = self._words_of(kind, rows, split)
            out["metadata"] = metadata_score(fitted["metadata"], rows, prior, sw)
        if "memory" in fitted:
            out["memory"] = score_memory(qtype, fitted["memory"], rows)
        return out


def verdicts(qtype: str, kind: str, chance: float, split: str, text: dict[str, float | None],
             panels: dict[str, Any], scene_seen: bool) -> list[dict[str, Any]]:
    """One verdict per baseline with a target; ``scene_seen``: the split has train scenes."""
    t = target(kind, chance)
    if t is None:
        return []
    out = []

    def add(panel: str, baseline: str, value: float, must: bool) -> None:
        out.append({"qtype": qtype, "split": split, "panel": panel, "baseline": baseline, "value": value,
                    "target": t, "must_hold": must, "ok": value <= t})

    if split != SUBSET_SPLIT:
        for b, v in text.items():
            if v is not None:
                add("text", b, v, True)
        for col, e in panels.get("metadata", {}).items():
            add("metadata", col, e["best"], e["allowed"])
    for b, v in panels.get("memory", {}).items():
        scene = b in SCENE_MEMORY
        must = not scene or not scene_seen or split == SUBSET_SPLIT or qtype in SCENE_NEUTRAL
        add("memory", b, v, must)
    return out


def _f(v: float | None) -> str:
    return "–" if v is None else f"{v:.3f}"


def panels_markdown(result: dict[str, Any], qtypes: list[str]) -> str:
    """The metadata and memory panels as Markdown tables, and the verdicts that fail."""
    lines = ["Metadata panel: the best rule of each column beside the question (fitted on train; "
             "*allowed* columns are ones a model may read, and must meet the type's target; "
             "`type_rows_in_episode` is what only the release's other question rows tell, which no track "
             "reads, as a question is posed alone; the others are annotations; both reported).", ""]
    cols = [c for c in METADATA_COLUMNS
            if any(c in s.get("metadata", {}) for q in qtypes
                   for s in result["qtypes"][q]["splits"].values())]
    lines.append("| qtype | split | " + " | ".join(
        f"{c} (allowed)" if c in ALLOWED else c
        for c in cols) + " | target |")
    lines.append("|---|---|" + "---:|" * (len(cols) + 1))
    for q in qtypes:
        e = result["qtypes"][q]
        for split, s in e["splits"].items():
            if "metadata" not in s:
                continue
            cells = [_f(s["metadata"].get(c, {}).get("best")) for c in cols]
            lines.append(f"| {q} | {split} | " + " | ".join(cells) + f" | {_f(e.get('panel_target'))} |")
    lines += ["", "Memory panel: what remembering the train episodes' scenes and room types answers "
              "(share of a scene's or room type's train episodes that surely saw the type, the majority "
              "answer per scene + named types, a logistic regression on scene, room type and type).", ""]
    titles = " | ".join(MEMORY_TITLES[b] for b in MEMORY_BASELINES)
    lines.append(f"| qtype | split | {titles} | target |")
    lines.append("|---|---|" + "---:|" * (len(MEMORY_BASELINES) + 1))
    for q in qtypes:
        e = result["qtypes"][q]
        for split, s in e["splits"].items():
            if "memory" in s:
                cells = [_f(s["memory"][b]) for b in MEMORY_BASELINES]
                lines.append(f"| {q} | {split} | " + " | ".join(cells) + f" | {_f(e.get('panel_target'))} |")
        sub = e.get(SUBSET_SPLIT)
        if sub:
            cells = [_f(sub["memory"][b]) for b in MEMORY_BASELINES]
            target_cell = _f(e.get("panel_target"))
            lines.append(f"| {q} | {SUBSET_SPLIT} | " + " | ".join(cells) + f" | {target_cell} |")
    bad = [v for v in result.get("verdicts", []) if not v["ok"]]
    must = [v for v in bad if v["must_hold"]]
    lines += ["", f"Verdicts: {len(result.get('verdicts', []))} targets, {len(bad)} over "
              f"({len(must)} that must hold)."]
    if must:
        lines.append("Over a target that must hold: " + ", ".join(
            f"`{v['qtype']}` {v['split']} {v['panel']}/{v['baseline']} {v['value']:.3f} > {v['target']:.3f}"
            for v in must))
    return "\n".join(lines)
