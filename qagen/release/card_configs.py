"""The card's part on the other configs a release carries (its manifest's ``configs``: the
``extended`` types in ``<release>/extended/``): a front-matter config per folder, and a section
with each type's rows per split, its answer balance and its best text-only, room and scene
baselines, all read from the config folder's own files (manifest, shards, ``audit.json``)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import pyarrow.compute as pc

from qagen.plumbing.fileio import read_json
from qagen.plumbing.qtypes import spec
from qagen.plumbing.releases import named_configs
from qagen.plumbing.schema import QA_SPLITS

from .configs import release_types
from .stats import counts, read_manifest, read_split, release_splits

EVAL = ("valid_seen", "valid_unseen")


def config_folders(release: Path, manifest: dict[str, Any]) -> dict[str, Path]:
    """name → folder of every config the release's manifest names."""
    return {n: release / Path(e["path"]).parent for n, e in sorted(named_configs(manifest).items())}


def configs_front_matter(release: Path, manifest: dict[str, Any]) -> list[str]:
    """The front matter's configs for them (after ``default`` and ``episodes``)."""
    lines: list[str] = []
    for name, folder in config_folders(release, manifest).items():
        rel = folder.relative_to(release).as_posix()
        lines += [f"- config_name: {name}", "  data_files:"]
        for s in release_splits(folder):
            lines += [f"  - split: {s}", f"    path: {rel}/{s}/*.parquet"]
    return lines


def _share(n: int, total: int) -> str:
    return f"{100 * n / total:.1f} %" if total else "–"


def balance_cell(kind: str, per_split: list[tuple[list[str], list[list[str]]]]) -> str:
    """How a type's answers are spread in each split (``(answers, choices)`` per split), in the
    terms of its kind of answers, the splits' figures joined by " / "."""
    def shares(f) -> str:
        return " / ".join(f(a, c) for a, c in per_split)

    if kind == "yes_no":
        return "yes " + shares(lambda a, c: _share(sum(x == "yes" for x in a), len(a)))
    if kind == "either_or":
        return "first option " + shares(
            lambda a, c: _share(sum(x == o[0] for x, o in zip(a, c, strict=True)), len(a)))
    if kind == "count":
        keys = sorted({x for a, _ in per_split for x in a})
        return f"{', '.join(keys)}: " + shares(
            lambda a, c: ", ".join(_share(Counter(a)[k], len(a)).removesuffix(" %") for k in keys)) + " %"
    return "open answers, " + shares(lambda a, c: str(len(set(a)))) + " distinct"


def _pair(cells: list[Any]) -> str:
    return " / ".join("–" if v is None else f"{v:.3f}" for v in cells)


def config_table(folder: Path) -> list[str]:
    """One row per type of the config folder: rows per split, balance and baselines per valid split."""
    manifest = read_manifest(folder)
    audit = read_json(folder / "audit.json") if (folder / "audit.json").is_file() else {"qtypes": {}}
    with release_types(folder):
        table = counts(folder)
        splits = [s for s in QA_SPLITS if s in table]
        evals = [s for s in EVAL if s in table]
        rows = {s: read_split(folder, s, ["qtype", "answer", "choices"], manifest) for s in evals}
        qtypes = [q for q in dict.fromkeys(q for s in splits for q in table[s])]
        kinds = {q: spec(q).answers for q in qtypes}
    lines = [
        "| type | " + " | ".join(f"rows {s}" for s in splits) + " | balance (" + " / ".join(evals)
        + ") | best text-only | text target | best room | room target "
        "| scene, valid_seen |",
        "| --- | " + " | ".join("---:" for _ in splits) + " | --- | --- | --- | --- | --- | ---: |",
    ]
    for q in qtypes:
        per_split = []
        for s in evals:
            t = rows[s].filter(pc.equal(rows[s].column("qtype"), q))
            per_split.append((t.column("answer").to_pylist(), t.column("choices").to_pylist()))
        entry = audit["qtypes"].get(q, {})
        cells = {s: entry.get("splits", {}).get(s, {}) for s in evals}
        text = _pair([cells[s].get("best") for s in evals])
        room = _pair([cells[s].get("context", {}).get("room_best") for s in evals])
        targets = {cells[s].get("context", {}).get("target") for s in evals} - {None}
        scene = cells.get("valid_seen", {}).get("context", {}).get("accuracy", {}).get("scene_majority")
        cols = [f"`{q}`", *(f"{table[s].get(q, 0):,}" for s in splits), balance_cell(kinds[q], per_split),
                text, "–" if entry.get("target") is None else f"≤ {entry['target']:.3f}",
                room, f"≤ {min(targets):.2f}" if targets else "–", "–" if scene is None else f"{scene:.3f}"]
        lines.append("| " + " | ".join(cols) + " |")
    return lines


def configs_section(release: Path, manifest: dict[str, Any]) -> str:
    """The card's section on the configs beyond the nine types ("" for a release without any)."""
    parts = []
    for name, folder in config_folders(release, manifest).items():
        rel = folder.relative_to(release).as_posix()
        m = read_manifest(folder)
        total = sum(s.get("rows", 0) for s in m["splits"].values())
        parts += [
            f"### `{name}` (`{rel}/`)",
            "",
            f"{total:,} more questions of their own types, in a release-shaped folder of their own: "
            f"`{rel}/manifest.json` (`\"config\": \"{name}\"`), its shards `{rel}/<split>/part-*.parquet` "
            f"with the columns above, `{rel}/priors.json`, `{rel}/rules.json`, the episodes its rows "
            f"index (`{rel}/episodes/`) and its leakage audit (`{rel}/audit.json`). Every qagen reader "
            f"opens `{rel}` as a release (`qagen validate path/to/this/folder/{rel} --replay …` "
            f"re-derives each answer and its evidence); `load_dataset(\"path/to/this/folder\", "
            f"\"{name}\")` reads its splits. Balanced per split, per room type and question (per room "
            "type and object type for `count`), so the text-only and room baselines score chance by "
            "construction; the baselines are fitted on its `train` rows (pairs: valid_seen / valid_unseen):",
            "",
            *config_table(folder),
            "",
        ]
    return "\n".join(parts).rstrip("\n")


__all__ = ["balance_cell", "config_folders", "config_table", "configs_front_matter", "configs_section"]
