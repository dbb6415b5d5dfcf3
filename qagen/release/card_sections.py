"""Sections and tables of the dataset card (``qagen.release.card``): the column and backend texts, the
citations, and the tables built from a release's files."""

from __future__ import annotations

from typing import Any

import pyarrow as pa

from qagen.plumbing.qtypes import order
from qagen.plumbing.schema import COLUMN_ROLES, QA_ARROW_SCHEMA

COLUMN_DOCS = {
    "question_id": '"{episode_id}/{qtype}/{k:02d}", unique in the release',
    "split": "train, valid_seen, valid_unseen or ood",
    "episode_id": 'ALFRED task id of the episode ("" for ood)',
    "task_path": 'ALFRED "<task>/<trial>" path, as in oct21.json ("" for ood)',
    "scene": 'AI2-THOR scene, e.g. "FloorPlan202" ("" for ood)',
    "task_type": "ALFRED task type, e.g. pick_and_place_simple",
    "qtype": "question type (below)",
    "category": "object, action, temporal, summary or ood",
    "question": "the question or summary prompt",
    "answer": 'the answer ("yes"/"no", one of the choices, an action, or the summary)',
    "choices": "either/or questions: the two options in the order asked; else empty",
    "objects": "AI2-THOR object types the question names (object questions); else empty",
    "high_idx": "plan step the question is about, -1 if none",
    "annotation_idx": "ALFRED annotation used (summaries, human sentences), -1 if none",
    "evidence_states": "`state_idx` of the episode's rows in `episodes/<split>` that support the answer "
                       "(where a 'yes' object is surely seen, the named step's states); empty for a sure "
                       "absence",
}
# How each reader sees the column types (what tests/qagen/release/test_loaders.py checks).
READER_TYPES = {
    pa.string(): ("string", "str", "VARCHAR", "String", "Value('string')"),
    pa.list_(pa.string()): (
        "list<string>",
        "object (array of str)",
        "VARCHAR[]",
        "List(String)",
        "List(Value('string'))",
    ),
    pa.int32(): ("int32", "int32", "INTEGER", "Int32", "Value('int32')"),
    pa.list_(pa.int32()): (
        "list<int32>",
        "object (array of int32)",
        "INTEGER[]",
        "List(Int32)",
        "List(Value('int32'))",
    ),
}
BACKENDS = {
    "thor": (
        "AI2-THOR 2.1.0, replaying each episode's actions in the simulator ALFRED was recorded in. "
        "An object counts as seen when the simulator reports it visible in a frame, so occlusion, "
        "closed containers and distance are the simulator's own."
    ),
    "cache": (
        "AI2-THOR 2.1.0 metadata recorded on a machine with the simulator and replayed from those dumps: "
        "the same visibility as the simulator itself (occlusion, closed containers, distance)."
    ),
    "geometry": (
        "the headless geometric fallback (no simulator): the agent's poses follow exactly from the "
        "recorded actions, objects are boxes at their recorded positions, and an object counts as seen "
        "when its box reaches into the camera's view cone within 1.5 m, minus what closed containers hide. "
        "It has no occlusion model (an object behind another, or behind a wall segment, can count as "
        "seen) and static objects without a recorded position (windows, paintings) are never seen. "
        "Object yes/no and either/or answers are therefore approximations of what the video shows."
    ),
}
PAPER_BIBTEX = """@article{dechant2023summarize,
  title   = {Learning to Summarize and Answer Questions about a Virtual Robot's Past Actions},
  author  = {DeChant, Chad and Akinola, Iretiayo and Bauer, Daniel},
  journal = {Autonomous Robots},
  year    = {2023},
  doi     = {10.1007/s10514-023-10134-4},
  eprint  = {2306.09922},
  archivePrefix = {arXiv}
}"""
ALFRED_BIBTEX = """@inproceedings{shridhar2020alfred,
  title     = {{ALFRED}: A Benchmark for Interpreting Grounded Instructions for Everyday Tasks},
  author    = {Shridhar, Mohit and Thomason, Jesse and Gordon, Daniel and Bisk, Yonatan and
               Han, Winson and Mottaghi, Roozbeh and Zettlemoyer, Luke and Fox, Dieter},
  booktitle = {IEEE/CVF Conference on Computer Vision and Pattern Recognition (CVPR)},
  year      = {2020}
}"""


def find_backends(manifest: dict[str, Any]) -> dict[str, list[str]]:
    """Replay backends per split, from ``inputs.replay.<split>.backend`` ("cache,geometry" → both)."""
    replay = manifest.get("inputs", {}).get("replay", {})
    out: dict[str, list[str]] = {}
    if isinstance(replay, dict):
        for split in sorted(replay):
            entry = replay[split]
            if isinstance(entry, dict) and isinstance(entry.get("backend"), str):
                out[split] = sorted({b for b in entry["backend"].split(",") if b})
    # Older or hand-made manifests: a single backend name somewhere under inputs.
    if not out:
        for k, v in sorted(manifest.get("inputs", {}).items()):
            if "backend" in k.lower() and isinstance(v, str):
                out["all"] = sorted({b for b in v.split(",") if b})
    return out


def visibility_section(backends: dict[str, list[str]]) -> str:
    names = sorted({b for v in backends.values() for b in v})
    if not names:
        return "The manifest records no replay backend, so how visibility was obtained is unknown."
    per_split = "; ".join(f"{s}: `{', '.join(v)}`" for s, v in backends.items())
    lines = [
        "Object questions ask what the robot saw. Which objects were in view at each step comes from "
        f"replaying each episode ({per_split}). Action and temporal questions and the summaries come from "
        "ALFRED's plans and annotations and do not depend on the backend.",
        "",
    ]
    for b in names:
        lines.append(f"- `{b}`: " + BACKENDS.get(b, "no description is recorded for this backend."))
    return "\n".join(lines)


def cell(s: Any, limit: int = 160) -> str:
    text = ", ".join(s) if isinstance(s, list) else str(s)
    if len(text) > limit:
        text = text[: limit - 1].rstrip() + "…"
    return text.replace("|", "\\|").replace("\n", " ")


def schema_section(schema: pa.Schema = QA_ARROW_SCHEMA, annotations=()) -> str:
    """The columns of ``schema`` (a release's own: :func:`qagen.plumbing.schema.qa_arrow_schema`),
    each with its role and config (``annotations``: the columns the annotations config holds)."""
    lines = [
        "| column | role | config | Arrow | pandas | DuckDB | Polars | 🤗 datasets | meaning |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for f in schema:
        types = " | ".join(READER_TYPES[f.type])
        config = "annotations" if f.name in annotations else "default"
        lines.append(f"| `{f.name}` | {COLUMN_ROLES.get(f.name, '')} | {config} | {types} | "
                     f"{COLUMN_DOCS.get(f.name, '')} |")
    return "\n".join(lines)


def examples_section(rows: list[dict[str, Any]]) -> str:
    lines = ["| qtype | question | answer | choices | objects |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| `{r['qtype']}` | {cell(r['question'])} | {cell(r['answer'])} | "
            f"{cell(r['choices'])} | {cell(r['objects'])} |"
        )
    return "\n".join(lines)


def balance_section(balance: dict[str, dict[str, float]]) -> str:
    qtypes = order({q for v in balance.values() for q in v})
    lines = ["| qtype | " + " | ".join(balance) + " |", "|---|" + "---:|" * len(balance)]
    for q in qtypes:
        lines.append(f"| {q} | " + " | ".join(f"{balance[s].get(q, 0):.3f}" for s in balance) + " |")
    return "\n".join(lines)


def holdout_section(holdout: dict[str, Any] | None) -> str:
    if holdout is None:
        return "_`holdout.json` is not in this release yet (`qagen holdout RELEASE` writes it)._"
    counted = ", ".join(holdout.get("counted_on", []))
    pool = "movable types (named as object or movable receptacle by a task path)"
    summaries = "long summary or short summaries mention"
    held_by = "summaries"
    lines = [
        "For the paper's zero-shot protocol (train on questions about every object, but on no summary that "
        "mentions a held-out object; then summarize episodes that do), `holdout.json` holds three disjoint "
        f"sets of five AI2-THOR object types, drawn with seed {holdout['seed']} from the "
        f"{len(holdout.get('candidates', []))} most common {pool} after the "
        f"{len(holdout.get('top_excluded', []))} most common. *Most common* = the number of episodes (over "
        f"{counted}) whose {summaries} the type. A type is mentioned when one of its words "
        "(listed per set; the type name split into words plus the names annotators use, e.g. *keys* for "
        "KeyChain) occurs as whole words, singular or plural. Each set lists, per split, the episode ids "
        f"whose {held_by} mention any of its types; `qagen build --holdout holdout.json --holdout-set N` "
        "leaves those episodes' summary rows out and keeps their questions.",
        "",
        "| set | types | " + " | ".join(f"{s} episodes" for s in holdout.get("counted_on", [])) + " |",
        "|---|---|" + "---:|" * len(holdout.get("counted_on", [])),
    ]
    for s in holdout["sets"]:
        eps = " | ".join(f"{len(s['episodes'].get(sp, [])):,}" for sp in holdout.get("counted_on", []))
        lines.append(f"| {s['id']} | {', '.join(s['types'])} | {eps} |")
    lines += [
        "",
        "The 10 most common types, never held out: " + ", ".join(holdout.get("top_excluded", [])) + ".",
    ]
    return "\n".join(lines)


def audit_section(audit: dict[str, Any] | None) -> str:
    """The card's "Leakage audit" section from ``audit.json`` (None: not audited yet)."""
    from .audit import audit_markdown

    if audit is None:
        return "_`audit.json` is not in this release yet (`qagen audit RELEASE --write-card` adds it)._"
    verdict = (
        "Every yes/no type stays at or under 0.55 and every either/or type at or under 0.60 on both "
        "validation splits."
        if not audit["missed"]
        else "Some types miss their target; the notes under the table say why."
    )
    return (
        "How far can a model get without the episode: from the question text alone, or from the question "
        "and *where* the episode happened? Four text-only baselines are fitted on `train` and scored on the "
        "validation splits: the answer prior of the type, the majority answer of the exact question string, "
        "a TF-IDF word 1-2-gram logistic regression (yes/no: to the answer; either/or: to the answer's "
        "position), and, for either/or, the option more often an answer in train. Four context baselines, "
        "fitted on the same train rows, also know the room type and the scene (the second table). The "
        "paper's "
        "corpus let a model without vision reach about 0.63 on object yes/no and about 0.5 on action *just "
        "before*. " + verdict + " " + _context_verdict(audit) + _panels_verdict(audit) + "\n\n"
        + audit_markdown(audit)
    )


def _panels_verdict(audit: dict[str, Any]) -> str:
    """The metadata and memory panels' verdict (an audit made before them has none)."""
    if "verdicts" not in audit:
        return ""
    over = [v for v in audit["verdicts"] if v["must_hold"] and not v["ok"]]
    if not over:
        return (" Every baseline a model's inputs allow (text, the columns beside the question a model may "
                "read, room memory and, where it must hold, scene memory) meets its target.")
    return (f" {len(over)} baselines a model's inputs allow miss their target (listed under the memory "
            "panel); the audit fails on them.")


def _context_verdict(audit: dict[str, Any]) -> str:
    t = audit["context_targets"]
    missed = audit.get("context_missed", [])
    room = (
        f"Every room-type baseline stays at or under {t['yes_no']:.2f} (yes/no) and {t['either_or']:.2f} "
        "(either/or) on both validation splits"
        if not missed
        else "Room-type baselines over their target: "
        + ", ".join(f"`{m['qtype']}` on `{m['split']}` ({m['best']:.3f})" for m in missed)
    )
    split, target = t["scene"]["split"], t["scene"]["target"]
    over = [
        f"`{q}` ({e['splits'][split]['context']['accuracy']['scene_majority']:.3f})"
        for q, e in sorted(audit["qtypes"].items())
        if e["splits"].get(split, {}).get("context", {}).get("scene_meets_target") is False
    ]
    scene = (
        f"the scene baseline on `{split}` stays at or under {target:.2f} on every type"
        if not over
        else f"the scene baseline on `{split}` is over {target:.2f} on " + ", ".join(over)
    )
    return f"{room}; {scene}."
