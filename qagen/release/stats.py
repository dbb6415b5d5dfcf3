"""Counts per split × qtype of a release: the table ``qagen stats`` prints and the card's figure.

Also the one place the release tools (stats, audit, holdout, card) read a release folder, so
they all agree on which shards make up a split.
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from qagen.plumbing.fileio import read_json, write_bytes
from qagen.plumbing.qtypes import count_word, names, order, shipped
from qagen.plumbing.schema import OOD_SPLIT, QA_SPLITS

from .configs import config_of, with_release_types

# The paper's static set: questions of the nine question types per split (summaries not
# counted), shown beside our nine-type totals.
PAPER_TOTALS = {"train": 486_704, "valid_seen": 18_891, "valid_unseen": 19_097}
ALL_SPLITS = QA_SPLITS + (OOD_SPLIT,)


class ReleaseError(ValueError):
    """A release folder that cannot be read, naming the file at fault."""


def read_manifest(release: str | os.PathLike) -> dict[str, Any]:
    path = Path(release) / "manifest.json"
    if not path.is_file():
        raise ReleaseError(f"{path}: not found (is {release} a release folder?)")
    try:
        manifest = read_json(path)
    except ValueError as e:
        raise ReleaseError(f"{path}: not valid JSON: {e}") from e
    if not isinstance(manifest, dict) or not isinstance(manifest.get("splits"), dict):
        raise ReleaseError(f"{path}: splits: missing or not an object")
    return manifest


def shard_paths(release: str | os.PathLike, split: str, manifest: dict | None = None) -> list[Path]:
    """The split's shards: as listed in the manifest when it lists them, else ``<split>/part-*.parquet``."""
    release = Path(release)
    manifest = manifest if manifest is not None else read_manifest(release)
    listed = [s["path"] for s in manifest.get("shards", []) if s.get("split") == split]
    paths = [release / p for p in listed] if listed else sorted((release / split).glob("part-*.parquet"))
    for p in paths:
        if not p.is_file():
            raise ReleaseError(f"{p}: shard listed in {release / 'manifest.json'} is missing")
    return sorted(paths)


def release_splits(release: str | os.PathLike, manifest: dict | None = None) -> list[str]:
    """Splits present in the release, in the contract's order (train, valid_seen, valid_unseen, ood)."""
    manifest = manifest if manifest is not None else read_manifest(release)
    present = set(manifest["splits"]) | {s["split"] for s in manifest.get("shards", []) if "split" in s}
    known = [s for s in ALL_SPLITS if s in present]
    return known + sorted(present - set(known))


def annotation_paths(release: str | os.PathLike, split: str, manifest: dict | None = None) -> list[Path]:
    """The split's annotation shards (``annotations/<split>/``, from generator 7), as the manifest
    lists them; [] for a release whose question rows hold every column."""
    release = Path(release)
    manifest = manifest if manifest is not None else read_manifest(release)
    paths = [release / s["path"] for s in manifest.get("annotation_shards", []) if s.get("split") == split]
    for p in paths:
        if not p.is_file():
            raise ReleaseError(f"{p}: shard listed in {release / 'manifest.json'} is missing")
    return sorted(paths)


def _read(paths: list[Path], columns: Sequence[str] | None) -> pa.Table:
    tables = []
    for p in paths:
        try:
            tables.append(pq.read_table(p, columns=list(columns) if columns is not None else None))
        except (pa.ArrowInvalid, OSError, KeyError) as e:
            raise ReleaseError(f"{p}: cannot read: {e}") from e
    return pa.concat_tables(tables)


def read_split(
    release: str | os.PathLike,
    split: str,
    columns: Sequence[str] | None = None,
    manifest: dict | None = None,
) -> pa.Table:
    """One split as an Arrow table (selected columns only: reading is column-wise and cheap), every
    column of the row whichever config holds it: a release with an annotations config gives its
    columns joined to the question rows (the same rows in the same order, checked by id)."""
    manifest = manifest if manifest is not None else read_manifest(release)
    paths = shard_paths(release, split, manifest)
    if not paths:
        raise ReleaseError(f"{Path(release) / split}: no shards for split {split!r}")
    extra = annotation_paths(release, split, manifest)
    if not extra:
        return _read(paths, columns)
    have = pq.read_schema(paths[0]).names
    moved = [c for c in pq.read_schema(extra[0]).names if c != "question_id"]
    want = list(columns) if columns else have + moved
    a_cols = [c for c in want if c not in have and c in moved]
    q_cols = [c for c in want if c not in a_cols]
    q = _read(paths, q_cols + (["question_id"] if a_cols and "question_id" not in q_cols else []))
    if not a_cols:
        return q.select([c for c in want])
    a = _read(extra, ["question_id"] + a_cols)
    if a.num_rows != q.num_rows or not a.column("question_id").equals(q.column("question_id")):
        raise ReleaseError(f"{extra[0].parent}: annotation rows are not the question rows of "
                           f"{Path(release) / split} (question_id differs)")
    return pa.table({c: (a if c in a_cols else q).column(c) for c in want})


@with_release_types
def counts(release: str | os.PathLike) -> dict[str, dict[str, int]]:
    """``{split: {qtype: rows}}`` counted from the shards themselves (not copied from the manifest)."""
    manifest = read_manifest(release)
    out: dict[str, dict[str, int]] = {}
    for split in release_splits(release, manifest):
        qt = read_split(release, split, ["qtype"], manifest).column("qtype")
        vc = pc.value_counts(qt).to_pylist()
        found = {d["values"]: d["counts"] for d in vc}
        out[split] = {q: int(found[q]) for q in order(found)}
    return out


@with_release_types
def yes_no_balance(release: str | os.PathLike) -> dict[str, dict[str, float]]:
    """Share of "yes" among the answers of each yes/no qtype, per QA split."""
    manifest = read_manifest(release)
    out: dict[str, dict[str, float]] = {}
    for split in release_splits(release, manifest):
        if split == OOD_SPLIT:
            continue
        t = read_split(release, split, ["qtype", "answer"], manifest)
        rows: dict[str, float] = {}
        for q in names(answers="yes_no", ood=False):
            ans = pc.filter(t.column("answer"), pc.equal(t.column("qtype"), q))
            if len(ans):
                rows[q] = round(pc.sum(pc.equal(ans, "yes")).as_py() / len(ans), 4)
        out[split] = rows
    return out


@with_release_types
def option_balance(release: str | os.PathLike) -> dict[str, dict[str, float]]:
    """Share of either/or answers that are the first option, per either/or qtype and QA split."""
    manifest = read_manifest(release)
    out: dict[str, dict[str, float]] = {}
    for split in release_splits(release, manifest):
        if split == OOD_SPLIT:
            continue
        t = read_split(release, split, ["qtype", "answer", "choices"], manifest)
        rows: dict[str, float] = {}
        for q in names(answers="either_or"):
            sub = t.filter(pc.equal(t.column("qtype"), q))
            if len(sub):
                first = pc.list_element(sub.column("choices"), 0)
                rows[q] = round(pc.sum(pc.equal(sub.column("answer"), first)).as_py() / len(sub), 4)
        out[split] = rows
    return out


def question_total(counts: dict[str, int]) -> int:
    """Rows of the question types (the paper's nine, and any added since: what its totals count)."""
    return sum(counts.get(q, 0) for q in names(question=True))


def counts_table(table: dict[str, dict[str, int]], paper: bool = True) -> str:
    """Markdown table: one row per qtype, one column per split, then totals (and the paper's)."""
    splits = list(table)
    qtypes = order({q for s in splits for q in table[s]})
    lines = ["| qtype | " + " | ".join(splits) + " |", "|---|" + "---:|" * len(splits)]
    for q in qtypes:
        lines.append(f"| {q} | " + " | ".join(f"{table[s].get(q, 0):,}" for s in splits) + " |")
    lines.append("| **total** | " + " | ".join(f"**{sum(table[s].values()):,}**" for s in splits) + " |")
    if paper:
        nine = [f"{question_total(table[s]):,}" if s in PAPER_TOTALS else "–" for s in splits]
        # the question types counted (the shipped ones, and any registered since)
        label = f"{count_word(len(names(question=True)))} question types"
        lines.append(f"| {label} | " + " | ".join(nine) + " |")
        cells = [f"{PAPER_TOTALS[s]:,}" if s in PAPER_TOTALS else "–" for s in splits]
        lines.append(f"| paper, {count_word(len(shipped(question=True)))} question types | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


def counts_png(table: dict[str, dict[str, int]]) -> bytes:
    """Grouped horizontal bars of rows per qtype and split, log scale; byte-stable for equal input."""
    import matplotlib

    matplotlib.use("Agg")  # no display; also the only backend whose PNG bytes we rely on
    import matplotlib.pyplot as plt

    splits = list(table)
    qtypes = order({q for s in splits for q in table[s]})
    colors = {s: f"C{i}" for i, s in enumerate(splits)}
    with plt.rc_context({"font.family": "DejaVu Sans", "font.size": 9}):
        fig, ax = plt.subplots(figsize=(8, 0.45 * len(qtypes) + 1.2), dpi=100)
        labelled: set[str] = set()
        for k, q in enumerate(qtypes):
            # Only the splits that have the qtype get a bar (ood types live in one split only).
            have = [s for s in splits if table[s].get(q, 0) > 0]
            height = 0.8 / max(len(have), 1)
            for i, split in enumerate(have):
                y = k + (i - (len(have) - 1) / 2) * height
                label = None if split in labelled else split
                labelled.add(split)
                ax.barh(y, table[split][q], height=height, color=colors[split], label=label)
        ax.set_yticks(range(len(qtypes)), qtypes)
        ax.invert_yaxis()
        ax.set_xscale("log")
        ax.set_xlim(left=1)  # bars start at one row, so small splits (ood) read at their true size
        ax.set_xlabel("rows (log scale)")
        ax.set_title("Rows per question type and split")
        ax.legend(loc="lower right", fontsize=8)
        ax.grid(axis="x", alpha=0.3)
        fig.tight_layout()
        buf = io.BytesIO()
        # No Software/date chunks: the PNG depends only on the counts and the matplotlib version.
        fig.savefig(buf, format="png", metadata={"Software": None})
        plt.close(fig)
    return buf.getvalue()


@with_release_types
def write_stats(
    release: str | os.PathLike, out: str | os.PathLike | None = None
) -> tuple[dict[str, dict[str, int]], str]:
    """Count the release; return counts and table, and write ``<out>/counts.png`` when ``out`` is
    given. Nothing is written otherwise: a made release is data, so its figure is remade only into
    a folder the caller names (``make release`` names the release being made)."""
    table = counts(release)
    if out is not None:
        write_bytes(Path(out) / "counts.png", counts_png(table))
    # the paper's totals are of its nine types: an extended folder has none of them
    return table, counts_table(table, paper=config_of(release) is None)
