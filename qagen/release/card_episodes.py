"""The card's sections on the episodes config, the evidence of each answer, the scene-balanced
subset and how to evaluate a model: written only for a release that has them (its manifest lists
``episode_shards``; ``subsets/scene_balanced.json``, ``croissant.json`` beside it), from those files."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from qagen.plumbing.fileio import read_json
from qagen.plumbing.schema import EPISODE_ARROW_SCHEMA, EPISODES_DIR

from .card_sections import READER_TYPES
from .croissant import CROISSANT_FILE, EPISODE_DOCS
from .subset import SUBSET_FILE

_EPISODE_DOCS = EPISODE_DOCS | {
    "split": "train, valid_seen or valid_unseen",
    "episode_id": "ALFRED task id, as in the question rows",
    "x": "agent position (metres)", "y": "agent position (metres)", "z": "agent position (metres)",
    "rotation": "heading in degrees (0 = +z, 90 = +x)",
    "horizon": "camera pitch in degrees (positive looks down)",
}


def has_episodes(manifest: dict[str, Any]) -> bool:
    return bool(manifest.get("episode_shards"))


def _subset_lines(release: Path) -> list[str]:
    if not (release / SUBSET_FILE).is_file():
        return []
    s = read_json(release / SUBSET_FILE)
    lines = [
        "### Scene-balanced subset",
        "",
        f"`{SUBSET_FILE}` names {s['rows']:,} `{s['split']}` questions on which knowing the scene is no "
        "help: per object type, within each combination of the train-fitted baselines' answers (text-only, "
        "room, scene and the memory of what each scene holds), as many yes as no answers (either/or: first "
        f"as second option), drawn with seed {s['seed']}. Every "
        "`valid_seen` scene is a train scene, so on the whole split a model that memorises scenes looks "
        "better than it is; score it on this subset too. Baselines on the subset:",
        "",
        "| qtype | rows (of) | scene | best text-only | best room | best memory | text / room target |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for q, e in s["qtypes"].items():
        mem = "–" if e.get("memory_best") is None else f"{e['memory_best']:.3f}"
        lines.append(f"| `{q}` | {e['rows']:,} ({e['of']:,}) | {e['accuracy']['scene_majority']:.3f} | "
                     f"{e['text_best']:.3f} | {e['room_best']:.3f} | {mem} | "
                     f"≤ {e['text_target']:.2f} / ≤ {e['room_target']:.2f} |")
    return lines + [""]


def episodes_section(release: Path, manifest: dict[str, Any]) -> str:
    """Episodes, evidence, the subset and a five-line evaluation."""
    rows = {e["split"]: 0 for e in manifest["episode_shards"]}
    for e in manifest["episode_shards"]:
        rows[e["split"]] += e["rows"]
    schema = ["| column | Arrow | meaning |", "|---|---|---|"]
    for f in EPISODE_ARROW_SCHEMA:
        schema.append(f"| `{f.name}` | {READER_TYPES[f.type][0] if f.type in READER_TYPES else f.type} | "
                      f"{_EPISODE_DOCS.get(f.name, '')} |")
    croissant = (f" `{CROISSANT_FILE}` describes every config in MLCommons Croissant 1.0, "
                 "one record set each." if (release / CROISSANT_FILE).is_file() else "")
    return "\n".join([
        f"The second config, `episodes` (`{EPISODES_DIR}/<split>/part-NNNNN.parquet`: "
        + ", ".join(f"{s} {n:,}" for s, n in rows.items()) + " rows), has one row per replay state of each "
        "episode: what a model with perfect perception would know, never the plan's words, an annotation or "
        "an answer. State k is the state low action k is taken from, the last one the final state; `frame` "
        "is ALFRED's own image name of the frame that shows it (its first frame of that low action; the "
        "final state's is the episode's last frame). An object question is answered by whether some state's "
        "`seen_types` holds the type; a type is uncertain (never asked) when it is in some state's "
        "`uncertain_types` and in no state's `seen_types`." + croissant,
        "",
        *schema,
        "",
        "Each question row's `evidence_states` names the states (its episode's `state_idx`) that support "
        "its answer: where a \"yes\" object, or the object an either/or answer names, is surely seen; the "
        "states of the plan step an action answer names, or a temporal answer names (the step just "
        "before/after the one asked about); every state for a summary; none where the answer is a sure "
        "absence. `qagen validate` checks every row's evidence against the episode rows, and with "
        "`--replay` against the replay.",
        "",
        *_subset_lines(release),
        "### Evaluating a model",
        "",
        "```python",
        "import pandas as pd",
        'q, e = pd.read_parquet("valid_seen"), pd.read_parquet("episodes/valid_seen")',
        'seen = e.explode("seen_types").groupby("episode_id")["seen_types"].agg(set)  # perfect perception',
        'o = q[q.qtype == "object_yes_no"]',
        'pred = ["yes" if t[0] in seen[ep] else "no" for t, ep in zip(o.objects, o.episode_id)]',
        "print((pd.Series(pred, index=o.index) == o.answer).mean())",
        "```",
        "",
        "The reading above scores 1.0: put your model's answers in `pred` instead. `qagen score "
        "PREDICTIONS --release .` grades a file of answers per `question_id` as the paper's tables do.",
    ])


__all__ = ["episodes_section", "has_episodes"]
