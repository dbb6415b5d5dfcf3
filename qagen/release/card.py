"""The dataset card ``<release>/README.md``: Hugging Face front matter, then what a researcher
asks before using or citing the corpus. Its words are the template ``qagen/templates/card.md``;
this module gathers the figures from the release's own files (manifest, rules, shards,
``holdout.json``, ``audit.json``, ``fidelity.json``, ``previous.json``, ``counts.png``) and fills
the template in, the tables coming from :mod:`qagen.release.card_tables`, so the same release
always gives the same bytes.

A release, once made, is data: its card is written once, when the release is made, and stays as
it was (``releases/SHA256SUMS`` records every file of every committed release, card included, and
``qagen validate`` checks them). This module therefore knows only the current generator: no
section per generator version, no figure of an older release typed into prose. How the questions
are drawn comes from the release's rules record; what changed since the previous release is
computed from the two releases' files (``previous.json``, :mod:`qagen.release.previous`); why each
generator changed what it did is CHANGELOG.md's.

The rules record: a build writes ``rules.json`` beside the manifest rather than into it, so that
the newest release, whose manifest predates the record, still rebuilds byte for byte, manifest
included; releases made before that take theirs from the frozen table
``qagen/data/release_rules.json`` by generator version (:func:`qagen.plumbing.releases.release_rules`).
"""

from __future__ import annotations

import functools
import os
import re
from importlib import resources
from pathlib import Path
from string import Template
from typing import Any

import pyarrow.parquet as pq

from qagen.plumbing.errors import DataError
from qagen.plumbing.fileio import read_json, write_bytes
from qagen.plumbing.qtypes import type_list
from qagen.plumbing.releases import RULES_FILE, release_rules, sum_problems
from qagen.plumbing.schema import (
    ANALYSIS,
    COLUMN_ROLES,
    EPISODE_COLUMNS,
    EPISODES_DIR,
    OOD_SPLIT,
    SCHEMA_VERSION,
    qa_arrow_schema,
)

from . import card_tables as tables
from .configs import config_folders, folder_configs, with_release_types
from .croissant import CROISSANT_FILE, EPISODE_DOCS
from .previous import PREVIOUS_FILE, previous_summary, release_summary
from .stats import (
    PAPER_TOTALS,
    counts,
    counts_table,
    option_balance,
    question_total,
    read_manifest,
    release_splits,
    yes_no_balance,
)
from .subset import SUBSET_FILE


@functools.cache
def _sections() -> dict[str, str]:
    """The template's sections by name (its format: the note at the top of the file)."""
    text = (resources.files("qagen") / "templates" / "card.md").read_text(encoding="utf-8")
    parts = re.split(r"^@@ (\S+)\n", text, flags=re.M)[1:]
    return {name: body.strip("\n") for name, body in zip(parts[::2], parts[1::2], strict=True)}


def fill(section: str, /, **fields: Any) -> str:
    """A section of the template with its fields filled in (a missing one is an error)."""
    return Template(_sections()[section]).substitute(fields)


def entries(name: str) -> dict[str, str]:
    """A section of ``key: text`` lines as a dict."""
    return dict(line.split(": ", 1) for line in _sections()[name].splitlines())


def blocks(*parts: str) -> str:
    """Blocks of the card, one blank line between them; an empty one is left out."""
    return "\n\n".join(p for p in parts if p)


def _optional(release: Path, name: str) -> dict[str, Any] | None:
    return read_json(release / name) if (release / name).is_file() else None


def _names(items) -> str:
    return ", ".join(f"`{c}`" for c in items)


def front_matter(release: Path, manifest: dict[str, Any], splits: list[str], total: int) -> str:
    """The Hugging Face front matter: every config ``load_dataset`` opens, and the default
    config's features (its shards' own columns: from generator 7 without the analysis columns)."""
    size = "1M<n<10M" if total >= 1_000_000 else "100K<n<1M" if total >= 100_000 else "n<100K"
    configs = [("default", {s: f"{s}/*.parquet" for s in splits}),
               *(c for c in tables.hf_configs(release, manifest) if c[0] != "default")]
    schema = qa_arrow_schema(pq.read_schema(release / manifest["shards"][0]["path"]).names)
    return fill("front_matter", size=size, configs=tables.configs_yaml(configs),
                features=tables.features_yaml(schema))


def facts(manifest: dict[str, Any], rules: dict[str, Any], splits: list[str], total: int) -> str:
    backends = tables.find_backends(manifest)
    episodes = {s: manifest["splits"][s].get("episodes", 0) for s in splits if s != OOD_SPLIT}
    return fill("facts", generator=manifest.get("generator_version", "?"),
                schema=manifest.get("schema_version", SCHEMA_VERSION), seed=manifest.get("seed"),
                caps=tables.caps_phrase(manifest, rules),
                episodes=", ".join(f"{s} {n:,}" for s, n in episodes.items()),
                excluded=f"{len(manifest.get('excluded', [])):,}",
                backends=", ".join(sorted({b for v in backends.values() for b in v})) or "unknown",
                rows=f"{total:,}", shards=len(manifest.get("shards", [])))


def _containment(release: Path) -> str:
    c = (_optional(release, "fidelity.json") or {}).get("containment")
    if not c:
        return fill("rules.containment.none")
    from replay.report import containment_markdown  # the table `replay report` prints

    return containment_markdown(c)


def _limits(o: dict[str, Any]) -> str:
    parts = []
    if o["yes_no_negative_share_pct"] is not None:
        pairs = o["out_of_scene_pairs"]
        parts.append(fill("rules.limits.yes_no", share=o["yes_no_negative_share_pct"])
                     + (fill("rules.limits.pairs", pairs=pairs) if pairs is not None else ""))
    if o["either_or_negative_share_pct"] is not None:
        parts.append(fill("rules.limits.either_or", share=o["either_or_negative_share_pct"]))
    text = "; ".join(parts)
    return fill("rules.limits", limits=text[0].upper() + text[1:]) if parts else ""


def rules_section(release: Path, manifest: dict[str, Any], rules: dict[str, Any], splits: list[str]) -> str:
    """"How the questions are drawn", from the release's rules record and what its rows measured;
    a rule the release does not have (null in its record) has no bullet."""
    o = rules["objects"]
    states = ""
    if o["near_margin_m"] is not None:
        trusted = o["trusted_containers"]
        hide = fill("rules.hide.closed") if trusted is None else fill(
            "rules.hide.trusted", trusted=", ".join(trusted), precision=f"{o['trusted_precision']:g}")
        states = fill("rules.states", metres=f"{o['near_margin_m']:g}", degrees=f"{o['near_margin_deg']:g}",
                      hide=hide, states=tables.states_table(manifest), containment=_containment(release))
    negatives = tables.object_negatives(release, manifest, splits)
    total = sum(by["object_yes_no"]["negatives"] for by in negatives.values())
    inside = sum(by["object_yes_no"]["in_scene"] for by in negatives.values())
    pairs = read_json(Path(__file__).parents[1] / "data" / "confusable.json")["pairs"]
    own = (release / RULES_FILE).is_file()
    whose = fill("rules.own.file") if own else fill("rules.own.table", file=RULES_FILE)
    return blocks(
        fill("rules", caps=tables.caps_phrase(manifest, rules),
             scene=fill("rules.scene.own" if o["in_scene_negatives"] else "rules.scene.absent")),
        states, _limits(o),
        fill("rules.negatives", inside=f"{inside:,}", total=f"{total:,}",
             share=f"{inside / max(total, 1):.1%}", table=tables.negatives_table(negatives), pairs=len(pairs),
             names=", ".join(f"{a}–{b}" for a, b in pairs), whose=whose))


def _value(v: Any) -> str:
    if v is None:
        return "none"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, list):
        return ", ".join(map(str, v)) or "none"
    return f"{v:g}" if isinstance(v, float) else str(v)


def rule_changes(before: dict[str, Any], after: dict[str, Any]) -> list[str]:
    """One line per rule whose value differs between two summaries (caps, columns, object rules)."""
    labels = entries("rule_labels")
    b, a = before["rules"], after["rules"]
    changed = [(labels["max_per_type"], before["max_per_type"], after["max_per_type"])]
    changed += [(Template(labels["own_cap"]).substitute(qtype=q), b["own_caps"].get(q), a["own_caps"].get(q))
                for q in sorted(set(b["own_caps"]) | set(a["own_caps"]))]
    changed.append((labels["columns"], b["columns"], a["columns"]))
    keys = set(b["objects"]) | set(a["objects"])
    changed += [(labels.get(k, k), b["objects"].get(k), a["objects"].get(k))
                for k in [k for k in labels if k in keys] + sorted(keys - set(labels))]
    return [f"{label}: {_value(old)} → {_value(new)}" for label, old, new in changed if old != new]


def changes_section(release: Path) -> str:
    """"Changes since the previous release", from ``previous.json`` and this release's files."""
    before = previous_summary(release)
    if before is None:
        return fill("changes.none", file=PREVIOUS_FILE)
    after = release_summary(release)
    name = f"`{before['release']}`"
    changed = rule_changes(before, after)
    prev = read_json(release / PREVIOUS_FILE)
    rows = prev.get("splits") and fill("changes.rows", name=name, table=tables.no_longer_asked_table(prev))
    return blocks(
        fill("changes", name=name, generator=before["generator_version"],
             changes="\n".join(f"- {c}" for c in changed) if changed else fill("changes.same"),
             splits=tables.splits_table(before, after), baselines=tables.baselines_table(before, after)),
        rows)


def tracks_section(rules: dict[str, Any]) -> str:
    """What a model may read, per track, from the columns' declared roles (``COLUMN_ROLES``); for a
    release whose question rows hold every column (before generator 7), the columns it must not read."""
    analysis = [c for c in rules["columns"] if COLUMN_ROLES.get(c) == ANALYSIS]
    return fill("tracks", episode_columns=_names(EPISODE_COLUMNS), analysis=_names(analysis),
                where=fill("tracks.where.annotations" if rules.get("annotations") else "tracks.where.beside"))


def schema_section(release: Path, manifest: dict[str, Any], rules: dict[str, Any], splits: list[str],
                   table: dict[str, dict[str, int]]) -> str:
    """The Schema (with one example row per type), Counts and balance sections."""
    ours = {s: question_total(table[s]) for s in splits if s in PAPER_TOTALS}
    paper = ", ".join(fill("schema.paper", split=s, rows=f"{n:,}", paper=f"{PAPER_TOTALS[s]:,}",
                           change=f"{n / PAPER_TOTALS[s] - 1:+.1%}") for s, n in ours.items())
    figure = fill("schema.figure") + "\n\n" if (release / "counts.png").is_file() else ""
    columns = tables.columns_table(qa_arrow_schema(rules["columns"]), rules.get("annotations", ()),
                                   entries("column_docs"))
    return fill("schema", columns=columns,
                qtypes=type_list({q for s in table.values() for q in s}),
                examples=tables.examples_table(tables.example_rows(release, manifest, splits)),
                figure=figure, paper=paper, caps=tables.caps_phrase(manifest, rules),
                counts=counts_table(table),
                yes_no=tables.balance_table(yes_no_balance(release)),
                either_or=tables.balance_table(option_balance(release)))


def episodes_section(release: Path, manifest: dict[str, Any]) -> str:
    """The episodes config, the evidence of each answer, the scene-balanced subset and a five-line
    evaluation: only for a release that has episode rows."""
    if not manifest.get("episode_shards"):
        return ""
    rows = {e["split"]: 0 for e in manifest["episode_shards"]}
    for e in manifest["episode_shards"]:
        rows[e["split"]] += e["rows"]
    croissant = ""
    if (release / CROISSANT_FILE).is_file():
        croissant = " " + fill("episodes.croissant", file=CROISSANT_FILE)
    subset = ""
    if (release / SUBSET_FILE).is_file():
        s = read_json(release / SUBSET_FILE)
        subset = fill("episodes.subset", file=SUBSET_FILE, rows=f"{s['rows']:,}", split=s["split"],
                      seed=s["seed"], table=tables.subset_table(s))
    columns = tables.episode_columns_table(EPISODE_DOCS | entries("episode_docs"))
    return blocks(fill("episodes", folder=EPISODES_DIR, rows=", ".join(f"{s} {n:,}" for s, n in rows.items()),
                       croissant=croissant, columns=columns),
                  subset, fill("episodes.evaluate"))


def configs_section(release: Path, manifest: dict[str, Any]) -> str:
    """The configs beyond the nine types, from each config folder's own files ("" for none)."""
    folders = config_folders(release, manifest)
    return blocks(*([fill("configs")] if folders else []), *(
        fill("configs.folder", name=name, rel=folder.relative_to(release).as_posix(),
             total=f"{sum(s.get('rows', 0) for s in read_manifest(folder)['splits'].values()):,}",
             table=tables.config_table(folder))
        for name, folder in folders.items()))


def visibility_section(backends: dict[str, list[str]]) -> str:
    names = sorted({b for v in backends.values() for b in v})
    if not names:
        return fill("visibility.none")
    docs = entries("backends")
    return fill("visibility", per_split="; ".join(f"{s}: `{', '.join(v)}`" for s, v in backends.items()),
                backends="\n".join(f"- `{b}`: " + docs.get(b, docs["unknown"]) for b in names))


def holdout_section(holdout: dict[str, Any] | None) -> str:
    if holdout is None:
        return fill("holdout.none")
    return fill("holdout", seed=holdout["seed"], candidates=len(holdout.get("candidates", [])),
                top=len(holdout.get("top_excluded", [])), counted=", ".join(holdout.get("counted_on", [])),
                table=tables.holdout_table(holdout), excluded=", ".join(holdout.get("top_excluded", [])))


def audit_section(audit: dict[str, Any] | None) -> str:
    """"Leakage audit" from ``audit.json`` (None: not audited yet)."""
    from .audit import audit_markdown

    if audit is None:
        return fill("audit.none")
    t, missed = audit["context_targets"], audit.get("context_missed", [])
    room = (fill("audit.room.missed", over=", ".join(f"`{m['qtype']}` on `{m['split']}` ({m['best']:.3f})"
                                                      for m in missed)) if missed else
            fill("audit.room.met", yes_no=f"{t['yes_no']:.2f}", either_or=f"{t['either_or']:.2f}"))
    split, target = t["scene"]["split"], t["scene"]["target"]
    over = [f"`{q}` ({e['splits'][split]['context']['accuracy']['scene_majority']:.3f})"
            for q, e in sorted(audit["qtypes"].items())
            if e["splits"].get(split, {}).get("context", {}).get("scene_meets_target") is False]
    scene = fill("audit.scene.missed" if over else "audit.scene.met", split=split, target=f"{target:.2f}",
                 over=", ".join(over))
    panels = ""  # the metadata and memory panels' verdict (an audit made before them has none)
    if "verdicts" in audit:
        n = sum(v["must_hold"] and not v["ok"] for v in audit["verdicts"])
        panels = " " + (fill("audit.panels.missed", over=n) if n else fill("audit.panels.met"))
    return fill("audit", text=fill("audit.text.missed" if audit["missed"] else "audit.text.met"), room=room,
                scene=scene, panels=panels, tables=audit_markdown(audit))


@with_release_types
def render_card(release: str | os.PathLike) -> str:
    """The card's text (see the module docstring)."""
    release = Path(release)
    manifest = read_manifest(release)
    rules = release_rules(release, manifest)
    splits = release_splits(release, manifest)
    table = counts(release)
    total = sum(sum(v.values()) for v in table.values())
    return blocks(
        front_matter(release, manifest, splits, total),
        facts(manifest, rules, splits, total),
        rules_section(release, manifest, rules, splits),
        changes_section(release),
        fill("loading"),
        tracks_section(rules),
        schema_section(release, manifest, rules, splits, table),
        episodes_section(release, manifest),
        configs_section(release, manifest),
        visibility_section(tables.find_backends(manifest)),
        holdout_section(_optional(release, "holdout.json")),
        audit_section(_optional(release, "audit.json")),
        fill("closing", caps=tables.caps_phrase(manifest, rules)),
    ) + "\n"


def config_card(folder: Path) -> str:
    """``<config folder>/README.md``: front matter declaring the folder's own configs, so that
    ``load_dataset(folder)`` reads its question rows and ``load_dataset(folder, "episodes")`` its
    states (without it, datasets takes every parquet file below the folder as one table), and a
    pointer to the release's card, which documents them."""
    manifest = read_manifest(folder)
    return fill("config_card", configs=tables.configs_yaml(folder_configs(manifest)),
                name=manifest.get("config", folder.name)) + "\n"


def write_config_cards(release: Path) -> list[Path]:
    """Write ``README.md`` into every config folder the release's manifest names."""
    paths = []
    for folder in config_folders(release, read_manifest(release)).values():
        write_bytes(folder / "README.md", config_card(folder).encode())
        paths.append(folder / "README.md")
    return paths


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
