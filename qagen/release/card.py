"""The dataset card ``<release>/README.md``: Hugging Face front matter, then what a researcher
asks before using or citing the corpus. Built from the release's own files (manifest, rules,
shards, ``holdout.json``, ``audit.json``, ``fidelity.json``, ``previous.json``, ``counts.png``),
so the same release always gives the same bytes.

A release, once made, is data: its card is written once, when the release is made, and stays as
it was (``releases/SHA256SUMS`` records every file of every committed release, card included, and
``qagen validate`` checks them). This module therefore knows only the current generator: no
section per generator version, no figure of an older release typed into prose. How the questions
are drawn comes from the release's rules record (:mod:`qagen.release.card_rules`); what changed
since the previous release is computed from the two releases' files
(:mod:`qagen.release.card_previous`); why each generator changed what it did is CHANGELOG.md's.

The rules record: a build writes ``rules.json`` beside the manifest rather than into it, so that
the newest release, whose manifest predates the record, still rebuilds byte for byte, manifest
included; releases made before that take theirs from the frozen table
``qagen/data/release_rules.json`` by generator version (:func:`qagen.plumbing.releases.release_rules`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from qagen.plumbing.errors import DataError
from qagen.plumbing.fileio import read_json, write_bytes
from qagen.plumbing.qtypes import SPECS, type_list
from qagen.plumbing.releases import release_rules, sum_problems
from qagen.plumbing.schema import (
    ANALYSIS,
    COLUMN_ROLES,
    EPISODE_COLUMNS,
    OOD_SPLIT,
    QA_ARROW_SCHEMA,
    SCHEMA_VERSION,
    qa_arrow_schema,
)

from .card_configs import config_folders, configs_front_matter, configs_section, write_config_cards
from .card_episodes import episodes_section, has_episodes
from .card_previous import changes_section
from .card_rules import caps_phrase, rules_section
from .card_sections import (
    ALFRED_BIBTEX,
    PAPER_BIBTEX,
    audit_section,
    balance_section,
    examples_section,
    find_backends,
    holdout_section,
    schema_section,
    visibility_section,
)
from .configs import with_release_types
from .stats import (
    PAPER_TOTALS,
    counts,
    counts_table,
    option_balance,
    question_total,
    read_manifest,
    read_split,
    release_splits,
    yes_no_balance,
)


def _yaml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _hf_dtype(t: pa.DataType) -> str:
    if t == pa.list_(pa.string()):
        return "    list: string"
    if t == pa.list_(pa.int32()):
        return "    list: int32"
    return f"    dtype: {'string' if t == pa.string() else str(t)}"


def front_matter(splits: list[str], total_rows: int, schema: pa.Schema = QA_ARROW_SCHEMA,
                 more_configs: list[str] = ()) -> str:
    """The Hugging Face front matter: the questions config (the columns of ``schema``, the
    release's own), then ``more_configs`` (YAML lines: the episodes config)."""
    size = "1M<n<10M" if total_rows >= 1_000_000 else "100K<n<1M" if total_rows >= 100_000 else "n<100K"
    lines = [
        "---",
        "license: mit",
        "language:",
        "- en",
        f"pretty_name: {_yaml_str('ALFRED robot-action questions and summaries (qagen)')}",
        "task_categories:",
        "- question-answering",
        "- summarization",
        "size_categories:",
        f"- {size}",
        "tags:",
        "- robotics",
        "- embodied-ai",
        "- alfred",
        "- video-question-answering",
        "configs:",
        "- config_name: default",
        "  data_files:",
    ]
    for s in splits:
        lines += [f"  - split: {s}", f"    path: {s}/*.parquet"]
    lines += [*more_configs, "dataset_info:", "  features:"]
    for f in schema:
        lines += [f"  - name: {f.name}", _hf_dtype(f.type)]
    lines.append("---")
    return "\n".join(lines)


def example_rows(release: Path, manifest: dict, splits: list[str]) -> list[dict[str, Any]]:
    """One row per qtype: the smallest question_id of that type, from the first split that has it.

    valid_seen is looked at first: small, and the same in every rebuild.
    """
    order = [s for s in ("valid_seen", "valid_unseen", "train", OOD_SPLIT) if s in splits]
    cols = ["question_id", "qtype", "question", "answer", "choices", "objects"]
    out: dict[str, dict] = {}
    for split in order:
        t = read_split(release, split, cols, manifest)
        unknown = sorted(set(pc.unique(t.column("qtype")).to_pylist()) - set(SPECS))
        if unknown:  # a section of types the card cannot word: refused, not left out
            raise DataError(f"{release}: {split} has rows of question type(s) {', '.join(unknown)} without a "
                            "record (register the type's module before rendering its card)")
        for q in SPECS:
            if q in out:
                continue
            sub = t.filter(pc.equal(t.column("qtype"), q))
            if len(sub):
                i = pc.index(sub.column("question_id"), pc.min(sub.column("question_id"))).as_py()
                out[q] = {c: sub.column(c)[i].as_py() for c in cols}
    return [out[q] for q in SPECS if q in out]


def _optional(release: Path, name: str) -> dict[str, Any] | None:
    return read_json(release / name) if (release / name).is_file() else None


def _facts(release: Path, manifest: dict[str, Any], rules: dict[str, Any], splits: list[str],
           total: int) -> list[str]:
    """The title, what the corpus is, and its bullet facts."""
    backends = find_backends(manifest)
    backend_names = ", ".join(sorted({b for v in backends.values() for b in v})) or "unknown"
    episodes = {s: manifest["splits"][s].get("episodes", 0) for s in splits if s != OOD_SPLIT}
    return [
        "# ALFRED robot-action questions and summaries",
        "",
        "A question-answering and summarization corpus about a virtual robot's past actions, generated "
        "from every train, valid_seen and valid_unseen episode of ALFRED (Shridhar et al., CVPR 2020) "
        "with the method of DeChant, Akinola & Bauer, *Learning to Summarize and Answer Questions about a "
        "Virtual Robot's Past Actions* (Autonomous Robots, 2023; arXiv:2306.09922). Each row is one "
        "question (or summary prompt) about one episode, with its answer: questions about the objects the "
        "robot saw, the actions it took and their order, and short and long summaries of the episode. "
        "Pair a row with the episode's ego-centric frames (ALFRED, by `task_path`) to train a model that "
        "answers from what it saw.",
        "",
        f"- generator: qagen {manifest.get('generator_version', '?')}, schema "
        f"{manifest.get('schema_version', SCHEMA_VERSION)}, seed {manifest.get('seed')}, "
        f"at most {caps_phrase(manifest, rules)} per type and episode",
        "- episodes: " + ", ".join(f"{s} {n:,}" for s, n in episodes.items())
        + f"; excluded {len(manifest.get('excluded', [])):,} (listed with their reasons in `manifest.json`)",
        f"- replay backend: `{backend_names}`",
        f"- rows: {total:,} in {len(manifest.get('shards', []))} Parquet shards; `manifest.json` lists each "
        "shard with its row count and sha256",
    ]


LOADING = [
    "## Loading",
    "",
    "Any Parquet reader works; nothing from this project is needed.",
    "",
    "```python",
    "import pandas as pd",
    'df = pd.read_parquet("valid_seen")                       # one split',
    "import pyarrow.dataset as ds",
    'table = ds.dataset("train", format="parquet").to_table()',
    "import duckdb",
    "duckdb.sql(\"SELECT qtype, count(*) FROM 'train/*.parquet' GROUP BY qtype\")",
    "import polars as pl",
    'lf = pl.scan_parquet("valid_unseen/*.parquet")',
    "from datasets import load_dataset",
    'dsd = load_dataset("path/to/this/folder")               # splits from the configs above',
    "```",
]


def _schema_and_counts(release: Path, manifest: dict[str, Any], rules: dict[str, Any], splits: list[str],
                       table: dict[str, dict[str, int]]) -> list[str]:
    """The Schema (with one example row per type), Counts and balance sections."""
    has_figure = (release / "counts.png").is_file()
    figure = "![Rows per question type and split](counts.png)\n\n" if has_figure else ""
    paper_cmp = ", ".join(
        f"{s}: {question_total(table[s]):,} (paper {PAPER_TOTALS[s]:,}, "
        f"{question_total(table[s]) / PAPER_TOTALS[s] - 1:+.1%})"
        for s in splits if s in PAPER_TOTALS
    )
    return [
        "## Schema",
        "",
        "One row per question; the same columns in every split, each with its role (above) and the config "
        "that holds it. Types as each reader reports them (pandas 3; pandas 2 shows the string columns as "
        "`object`):",
        "",
        schema_section(qa_arrow_schema(rules["columns"]), rules.get("annotations", ())),
        "",
        f"Question types (`qtype`): {type_list({q for s in table.values() for q in s})}. One example row "
        "per type, from the data:",
        "",
        examples_section(example_rows(release, manifest, splits)),
        "",
        "## Counts",
        "",
        f"{figure}Rows per split and question type, beside the paper's totals of the nine question "
        f"types ({paper_cmp}). This release keeps at most {caps_phrase(manifest, rules)} per type and "
        "episode "
        "and leaves out the excluded episodes; both bear on how its counts compare with the paper's.",
        "",
        counts_table(table),
        "",
        "### Yes/no balance",
        "",
        'Share of "yes" answers per yes/no type (0.5 = balanced):',
        "",
        balance_section(yes_no_balance(release)),
        "",
        "Either/or questions: share of answers that are the first option (0.5 = the order tells nothing):",
        "",
        balance_section(option_balance(release)),
    ]


def tracks_section(rules: dict[str, Any]) -> list[str]:
    """What a model may read, per track, from the columns' declared roles (``COLUMN_ROLES``); for a
    release whose question rows hold every column (before generator 7), the columns it must not read."""
    annotations = rules.get("annotations", [])
    analysis = [c for c in rules["columns"] if COLUMN_ROLES.get(c) == ANALYSIS]
    where = ("in the `annotations` config (`annotations/<split>/part-*.parquet`, the question rows' "
             "`question_id` row for row)" if annotations else "beside the question in the same rows")
    episodes = ", ".join(f"`{c}`" for c in EPISODE_COLUMNS)
    return [
        "## What a model may read",
        "",
        "A track is exactly what a model receives; the answer and the analysis columns are never among it. "
        "A question is posed alone: a model reads no other question row (how many rows of a type an episode "
        "has follows the plan's length, and the audit reports what it would tell).",
        "",
        "| track | inputs |",
        "|---|---|",
        "| blind | the question row's `question`, `choices` and `qtype` |",
        f"| symbolic | the blind inputs, and that episode's rows of the `episodes` config (joined by "
        f"`episode_id`, in `state_idx` order): {episodes} |",
        "| frames | the blind inputs, and ALFRED's ego-centric images the episode rows' `frame` names "
        "(the paper's setting) |",
        "",
        "`question_id`, `split` and `episode_id` are keys: they join a question to its episode and carry "
        "no answer (the audit's metadata panel measures them too). `answer` is the gold. "
        "The analysis columns "
        f"({', '.join(f'`{c}`' for c in analysis)}) are {where}: what the generator knew of the answer and "
        "the plan, for error analysis and the audit only. Beside the question they give most answers "
        "outright (non-empty `evidence_states` is \"yes\"; the task folder names the task's objects), so "
        "a model that reads them is not evaluated on this benchmark.",
        "",
        "The episodes config holds what the robot did and saw, state by state. Its `high_idx` is the "
        "index of the plan step the robot was executing (its own step counter: a number, no text): it "
        "tells where one step of the robot's program ends, never what the step was; no step text or "
        "human annotation is in any input.",
    ]


def _closing(manifest: dict[str, Any], rules: dict[str, Any]) -> list[str]:
    """Citation, licence and limits."""
    return [
        "## Citation",
        "",
        "Cite the paper whose method this corpus implements, and ALFRED, whose episodes it is built from:",
        "",
        "```bibtex",
        PAPER_BIBTEX,
        "",
        ALFRED_BIBTEX,
        "```",
        "",
        "## Licence",
        "",
        "MIT, as qagen. ALFRED's data, from which the episodes, plans and human annotations here are "
        "derived, is itself released under the MIT licence (github.com/askforalfred/alfred).",
        "",
        "## Limits",
        "",
        "- Questions are generated from templates over ALFRED's plans and recorded states; their English is "
        "regular and narrow.",
        "- Short summaries are the annotators' task descriptions (ALFRED's crowd annotations, lower-cased, "
        "typos kept); long summaries narrate the episode's plan in simple English, as in the paper.",
        "- Object answers are only as good as the replay's visibility (above).",
        f"- At most {caps_phrase(manifest, rules)} per type and episode are kept (a seeded "
        "sample), so the counts differ from the paper's.",
        "- ALFRED's test splits have no plans, so there are no test rows; `valid_unseen` is the "
        "unseen-scene evaluation split.",
        "- Episodes the generator could not use are excluded, each with its reason in `manifest.json`.",
        "",
    ]


@with_release_types
def render_card(release: str | os.PathLike) -> str:
    """The card's text (see the module docstring)."""
    release = Path(release)
    manifest = read_manifest(release)
    rules = release_rules(release, manifest)
    splits = release_splits(release, manifest)
    table = counts(release)
    total = sum(sum(v.values()) for v in table.values())
    # the default config's features: its shards' own columns (from generator 7 without the
    # analysis columns, which the annotations config holds)
    question_columns = pq.read_schema(release / manifest["shards"][0]["path"]).names
    parts = [
        front_matter(splits, total, qa_arrow_schema(question_columns),
                     configs_front_matter(release, manifest)),
        "",
        *_facts(release, manifest, rules, splits, total),
        "",
        "## How the questions are drawn",
        "",
        rules_section(release, manifest, rules, splits),
        "",
        "## Changes since the previous release",
        "",
        changes_section(release),
        "",
        *LOADING,
        "",
        *tracks_section(rules),
        "",
        *_schema_and_counts(release, manifest, rules, splits, table),
        "",
        *(["## Episodes, evidence and evaluation", "", episodes_section(release, manifest), ""]
          if has_episodes(manifest) else []),
        *(["## More configs: question types beyond the paper's", "", configs_section(release, manifest), ""]
          if config_folders(release, manifest) else []),
        "## How visibility was obtained",
        "",
        visibility_section(find_backends(manifest)),
        "",
        "## Held-out objects (zero-shot)",
        "",
        holdout_section(_optional(release, "holdout.json")),
        "",
        "## Leakage audit",
        "",
        audit_section(_optional(release, "audit.json")),
        "",
        *_closing(manifest, rules),
    ]
    return "\n".join(parts)


def write_card(release: str | os.PathLike) -> Path:
    """Write ``<release>/README.md`` (and each config folder's, which declares its configs to
    ``load_dataset``); return its path. A made release (``SHA256SUMS`` records it) keeps its card:
    where this code renders it otherwise, nothing is written and :class:`DataError` says so."""
    from qagen.corpus.generate import GENERATOR_VERSION

    path = Path(release) / "README.md"
    text = render_card(release).encode()
    made = sum_problems(release) is not None
    version = read_manifest(release).get("generator_version")
    old_card = path.read_bytes() if path.is_file() else None
    if (made or (version != GENERATOR_VERSION and old_card is not None)) and old_card != text:
        why = ("is a made release (SHA256SUMS records it)" if made else
               f"was made by generator {version}, and this code renders generator {GENERATOR_VERSION}'s card")
        old, new = (old_card or b"").decode().splitlines(), text.decode().splitlines()
        differ = sum(a != b for a, b in zip(old, new, strict=False)) + abs(len(old) - len(new))
        raise DataError(f"{path}: {Path(release).name} {why}; its card stays as it was "
                        f"(this code would write {differ} line(s) otherwise)")
    write_bytes(path, text)
    write_config_cards(Path(release))
    return path
