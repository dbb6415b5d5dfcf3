"""The card's part on the other configs a release carries (its manifest's ``configs``: the
``extended`` types in ``<release>/extended/``): a front-matter config per folder, and a section
with each type's rows per split, its answer balance and its best text-only, room and scene
baselines, all read from the config folder's own files (manifest, shards, ``audit.json``)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import pyarrow.compute as pc

from qagen.plumbing.fileio import read_json, write_bytes
from qagen.plumbing.qtypes import spec
from qagen.plumbing.releases import named_configs
from qagen.plumbing.schema import ANNOTATIONS_DIR, EPISODES_DIR, QA_SPLITS

from .configs import release_types
from .stats import counts, read_manifest, read_split

EVAL = ("valid_seen", "valid_unseen")


def config_folders(release: Path, manifest: dict[str, Any]) -> dict[str, Path]:
    """name → folder of every config the release's manifest names."""
    return {n: release / Path(e["path"]).parent for n, e in sorted(named_configs(manifest).items())}


# A release folder's own data configs, by the manifest key that lists their shards: the question
# rows (``default``, what ``load_dataset(folder)`` returns), their analysis columns (from generator 7)
# and the episodes' replay states (from generator 5).
DATA_CONFIGS = (("default", "shards"), (ANNOTATIONS_DIR, "annotation_shards"),
                (EPISODES_DIR, "episode_shards"))


def data_files(manifest: dict[str, Any], key: str) -> dict[str, str]:
    """split → the glob of its shards of one manifest list (``shards``, ...), the splits in the
    corpus's order; {} where the manifest has no such shards."""
    dirs = {e["split"]: Path(e["path"]).parent.as_posix() for e in manifest.get(key, [])}
    order = [s for s in QA_SPLITS if s in dirs] + sorted(set(dirs) - set(QA_SPLITS))
    return {s: f"{dirs[s]}/*.parquet" for s in order}


def folder_configs(manifest: dict[str, Any], prefix: str = "",
                   tag: str = "") -> list[tuple[str, dict[str, str]]]:
    """(config name, split → data files) of one release folder's configs; ``prefix``: the folder's
    path in the release, ``tag``: its config's name (``extended``: ``extended``,
    ``extended_annotations``, ``extended_episodes``)."""
    out = []
    for name, key in DATA_CONFIGS:
        files = data_files(manifest, key)
        if files:
            out.append((config_name(name, tag), {s: prefix + f for s, f in files.items()}))
    return out


def config_name(kind: str, tag: str = "") -> str:
    """The card's name of a folder's config of ``kind`` (``DATA_CONFIGS``), ``tag`` the folder's
    config name ("" for the release folder itself)."""
    return (tag if kind == "default" else f"{tag}_{kind}") if tag else kind


def hf_configs(release: Path, manifest: dict[str, Any]) -> list[tuple[str, dict[str, str]]]:
    """Every config ``load_dataset(release, name)`` opens: the folder's own, then those of each
    config folder its manifest names, each with its own data files (one shape of row per config)."""
    out = folder_configs(manifest)
    for name, folder in config_folders(release, manifest).items():
        rel = folder.relative_to(release).as_posix()
        out += folder_configs(read_manifest(folder), rel + "/", name)
    return out


def configs_yaml(configs: list[tuple[str, dict[str, str]]]) -> list[str]:
    """The front matter's ``configs:`` entries (YAML lines) for ``configs``."""
    lines: list[str] = []
    for name, files in configs:
        lines += [f"- config_name: {name}", "  data_files:"]
        for s, path in files.items():
            lines += [f"  - split: {s}", f"    path: {path}"]
    return lines


def configs_front_matter(release: Path, manifest: dict[str, Any]) -> list[str]:
    """The front matter's configs after ``default``: the annotations and episodes configs, and
    every config folder's own."""
    return configs_yaml([c for c in hf_configs(release, manifest) if c[0] != "default"])


def config_card(folder: Path) -> str:
    """``<config folder>/README.md``: front matter declaring the folder's own configs, so that
    ``load_dataset(folder)`` reads its question rows and ``load_dataset(folder, "episodes")`` its
    states (without it, datasets takes every parquet file below the folder as one table), and a
    pointer to the release's card, which documents them."""
    manifest = read_manifest(folder)
    name = manifest.get("config", folder.name)
    return "\n".join([
        "---", "license: mit", "configs:", *configs_yaml(folder_configs(manifest)), "---", "",
        f"# `{name}`", "",
        f"The `{name}` config of the release one folder up, as a release folder of its own: its question "
        "rows (`<split>/`), their annotations (`annotations/<split>/`, where the release has them) and the "
        "episodes they index (`episodes/<split>/`). The release's card (`../README.md`) documents them.", "",
    ])


def write_config_cards(release: Path) -> list[Path]:
    """Write ``README.md`` into every config folder the release's manifest names."""
    paths = []
    for folder in config_folders(release, read_manifest(release)).values():
        write_bytes(folder / "README.md", config_card(folder).encode())
        paths.append(folder / "README.md")
    return paths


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


__all__ = ["DATA_CONFIGS", "balance_cell", "config_card", "config_folders", "config_name", "config_table",
           "configs_front_matter", "configs_section", "configs_yaml", "data_files", "folder_configs",
           "hf_configs", "write_config_cards"]
