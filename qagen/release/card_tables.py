"""The tables of the dataset card (:mod:`qagen.release.card`) and the figures it reads from a
release's files (its caps, its replay backends, its object negatives): its columns as each reader
types them, one example row per type, answer balance, the object negatives and states, the
held-out sets, what changed since the previous release, the episode rows, the scene-balanced
subset and each config folder's types. Tables and their column heads only: the sentences around
them are the card's template, ``qagen/templates/card.md``."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc

from qagen.corpus.visibility import STATES
from qagen.plumbing.errors import DataError
from qagen.plumbing.fileio import read_json
from qagen.plumbing.qtypes import SPECS, order, spec
from qagen.plumbing.releases import cap_of
from qagen.plumbing.schema import COLUMN_ROLES, EPISODE_ARROW_SCHEMA, OOD_SPLIT, QA_SPLITS, QTYPES

from .configs import config_folders, folder_configs, release_types
from .previous import OBJECT_QTYPES
from .stats import ALL_SPLITS, PAPER_TOTALS, counts, read_manifest, read_split

# How each reader sees the column types (what tests/qagen/release/test_loaders.py checks):
# Arrow, pandas, DuckDB, Polars, datasets.
READER_TYPES = {
    pa.string(): ("string", "str", "VARCHAR", "String", "Value('string')"),
    pa.list_(pa.string()): ("list<string>", "object (array of str)", "VARCHAR[]", "List(String)",
                            "List(Value('string'))"),
    pa.int32(): ("int32", "int32", "INTEGER", "Int32", "Value('int32')"),
    pa.list_(pa.int32()): ("list<int32>", "object (array of int32)", "INTEGER[]", "List(Int32)",
                           "List(Value('int32'))"),
}
EVAL = ("valid_seen", "valid_unseen")


def md_table(head: Iterable[str], rows: Iterable[Iterable[Any]], align: str, spaced: bool = False) -> str:
    """A Markdown table; ``align`` has an ``l`` or ``r`` per column, ``spaced`` puts spaces around
    the separator's dashes (the card has both forms, and its bytes stay as they were)."""
    seps = ["---:" if a == "r" else "---" for a in align]
    rule = "| " + " | ".join(seps) + " |" if spaced else f"|{'|'.join(seps)}|"
    lines = ["| " + " | ".join(head) + " |", rule]
    lines += ["| " + " | ".join(map(str, r)) + " |" for r in rows]
    return "\n".join(lines)


def cell(s: Any, limit: int = 160) -> str:
    text = ", ".join(s) if isinstance(s, list) else str(s)
    if len(text) > limit:
        text = text[: limit - 1].rstrip() + "…"
    return text.replace("|", "\\|").replace("\n", " ")


def caps_phrase(manifest: dict[str, Any], rules: dict[str, Any]) -> str:
    """"14 questions (10 of `object_yes_no`, ...)": the run's cap and the types whose own cap is lower."""
    most = manifest["max_per_type"]
    by_cap: dict[int, list[str]] = {}
    for q in QTYPES:
        if cap_of(rules, most, q) < most:
            by_cap.setdefault(cap_of(rules, most, q), []).append(f"`{q}`")
    own = "; ".join(f"{c} of {', '.join(qs)}" for c, qs in sorted(by_cap.items()))
    return f"{most} questions ({own})" if own else f"{most} questions"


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



def _hf_dtype(t: pa.DataType) -> str:
    if t in (pa.list_(pa.string()), pa.list_(pa.int32())):
        return f"    list: {t.value_type}"
    return f"    dtype: {'string' if t == pa.string() else str(t)}"


def features_yaml(schema: pa.Schema) -> str:
    """The front matter's ``dataset_info.features`` entries of ``schema``'s columns."""
    return "\n".join(f"  - name: {f.name}\n{_hf_dtype(f.type)}" for f in schema)


def hf_configs(release: Path, manifest: dict[str, Any]) -> list[tuple[str, dict[str, str]]]:
    """Every config ``load_dataset(release, name)`` opens: the folder's own, then those of each
    config folder its manifest names, each with its own data files (one shape of row per config)."""
    out = folder_configs(manifest)
    for name, folder in config_folders(release, manifest).items():
        out += folder_configs(read_manifest(folder), folder.relative_to(release).as_posix() + "/", name)
    return out


def configs_yaml(configs: list[tuple[str, dict[str, str]]]) -> str:
    """The front matter's ``configs:`` entries for ``configs`` ((name, split → data files))."""
    lines: list[str] = []
    for name, files in configs:
        lines += [f"- config_name: {name}", "  data_files:"]
        for s, path in files.items():
            lines += [f"  - split: {s}", f"    path: {path}"]
    return "\n".join(lines)


def columns_table(schema: pa.Schema, annotations: Iterable[str], docs: dict[str, str]) -> str:
    """The columns of ``schema`` (a release's own), each with its role, its config (``annotations``:
    the columns the annotations config holds), its type per reader and ``docs``' meaning."""
    return md_table(
        ["column", "role", "config", "Arrow", "pandas", "DuckDB", "Polars", "🤗 datasets", "meaning"],
        ([f"`{f.name}`", COLUMN_ROLES.get(f.name, ""), "annotations" if f.name in annotations else "default",
          *READER_TYPES[f.type], docs.get(f.name, "")] for f in schema), "l" * 9)


def example_rows(release: Path, manifest: dict, splits: list[str]) -> list[dict[str, Any]]:
    """One row per qtype: the smallest question_id of that type, from the first split that has it.

    valid_seen is looked at first: small, and the same in every rebuild.
    """
    cols = ["question_id", "qtype", "question", "answer", "choices", "objects"]
    out: dict[str, dict] = {}
    for split in [s for s in ("valid_seen", "valid_unseen", "train", OOD_SPLIT) if s in splits]:
        t = read_split(release, split, cols, manifest)
        unknown = sorted(set(pc.unique(t.column("qtype")).to_pylist()) - set(SPECS))
        if unknown:  # a section of types the card cannot word: refused, not left out
            raise DataError(f"{release}: {split} has rows of question type(s) {', '.join(unknown)} without a "
                            "record (register the type's module before rendering its card)")
        for q in [q for q in SPECS if q not in out]:
            sub = t.filter(pc.equal(t.column("qtype"), q))
            if len(sub):
                i = pc.index(sub.column("question_id"), pc.min(sub.column("question_id"))).as_py()
                out[q] = {c: sub.column(c)[i].as_py() for c in cols}
    return [out[q] for q in SPECS if q in out]


def examples_table(rows: list[dict[str, Any]]) -> str:
    return md_table(["qtype", "question", "answer", "choices", "objects"],
                    ([f"`{r['qtype']}`", *(cell(r[c]) for c in ("question", "answer", "choices", "objects"))]
                     for r in rows), "lllll")


def balance_table(balance: dict[str, dict[str, float]]) -> str:
    return md_table(["qtype", *balance], ([q, *(f"{balance[s].get(q, 0):.3f}" for s in balance)]
                                          for q in order({q for v in balance.values() for q in v})),
                    "l" + "r" * len(balance))


def object_negatives(release: Path, manifest: dict[str, Any], splits: list[str]) -> dict[str, dict[str, Any]]:
    """Per split and object qtype: how many negatives (a yes/no "no", an either/or's wrong option)
    there are, and how many name a type that an episode of the same scene saw (a "yes", or an
    either/or answer, anywhere in the release). Those are the in-scene negatives: a model that
    memorised which types a scene holds cannot reject them."""
    seen: set[tuple[str, str]] = set()
    negatives: dict[str, dict[str, list[tuple[str, str]]]] = {}
    for split in [s for s in splits if s != OOD_SPLIT]:
        t = read_split(release, split, ["qtype", "scene", "answer", "choices", "objects"], manifest)
        d = t.filter(pc.is_in(t.column("qtype"), pa.array(OBJECT_QTYPES))).to_pydict()
        negatives[split] = {q: [] for q in OBJECT_QTYPES}
        for q, scene, answer, choices, objects in zip(
            d["qtype"], d["scene"], d["answer"], d["choices"], d["objects"], strict=True
        ):
            if len(objects) < (1 if q == "object_yes_no" else 2):
                continue  # a row that does not name its object types (hand-made) counts for neither
            if q == "object_yes_no":
                (seen.add if answer == "yes" else negatives[split][q].append)((scene, objects[0]))
            else:
                i = choices.index(answer)
                seen.add((scene, objects[i]))
                negatives[split][q].append((scene, objects[1 - i]))
    return {
        split: {q: {"negatives": len(v), "in_scene": sum(p in seen for p in v)} for q, v in by.items()}
        for split, by in negatives.items()
    }


def negatives_table(counts: dict[str, dict[str, Any]]) -> str:
    def cells(by: dict[str, Any]) -> list[str]:
        out = []
        for q in OBJECT_QTYPES:
            n, k = by[q]["negatives"], by[q]["in_scene"]
            out += [f"{n:,}", f"{k:,} ({k / n:.1%})" if n else "0"]
        return out

    return md_table(["split", *(f"{q} negatives | in-scene" for q in OBJECT_QTYPES)],
                    ([split, *cells(by)] for split, by in counts.items()), "l" + "rr" * len(OBJECT_QTYPES))


def states_table(manifest: dict[str, Any]) -> str:
    """Object types per episode in each state, on average, per split (the manifest's ``object_states``)."""
    states = {s: manifest["splits"].get(s, {}).get("object_states") for s in QA_SPLITS}
    rows = ([s, *(f"{st[k]:.1f}" for k in STATES)] for s, st in states.items() if st)
    return md_table(["split", *STATES], rows, "l" + "r" * len(STATES), spaced=True)


def holdout_table(holdout: dict[str, Any]) -> str:
    splits = holdout.get("counted_on", [])
    rows = ([s["id"], ", ".join(s["types"]), *(f"{len(s['episodes'].get(sp, [])):,}" for sp in splits)]
            for s in holdout["sets"])
    return md_table(["set", "types", *(f"{s} episodes" for s in splits)], rows, "ll" + "r" * len(splits))


def _change(before: float | None, after: float | None) -> str:
    return " → ".join("–" if v is None else f"{v:.3f}" for v in (before, after))


def splits_table(before: dict[str, Any], after: dict[str, Any]) -> str:
    """Rows per split of two release summaries, and the nine types' share of the paper's count."""
    rows = []
    for s in [s for s in ALL_SPLITS if s in before["rows"] and s in after["rows"]]:
        share = ""
        if s in after["question_rows"] and s in before["question_rows"]:
            b, a = before["question_rows"][s], after["question_rows"][s]
            share = f"{b:,} ({b / PAPER_TOTALS[s]:.1%}) → {a:,} ({a / PAPER_TOTALS[s]:.1%})"
        rows.append([s, f"{before['rows'][s]:,} → {after['rows'][s]:,}", share])
    return md_table(["split", "rows", "nine question types (share of the paper's count)"], rows, "lrr", True)


# The baselines the table compares: (evaluation split, which baseline of the summary).
BASELINE_CELLS = (("valid_seen", "text"), ("valid_unseen", "text"), ("valid_seen", "scene"))


def baselines_table(before: dict[str, Any], after: dict[str, Any]) -> str:
    rows = []
    for q in sorted(after["baselines"], key=lambda q: (QTYPES + (q,)).index(q)):
        by, old = after["baselines"][q], before["baselines"].get(q, {})
        rows.append([f"`{q}`", *(_change(old.get(s, {}).get(k), by.get(s, {}).get(k))
                                 for s, k in BASELINE_CELLS)])
    return md_table(["qtype", "text-only, valid_seen", "text-only, valid_unseen", "scene, valid_seen"], rows,
                    "lrrr", True)


def no_longer_asked_table(prev: dict[str, Any]) -> str:
    """Per split and object type, the rows of the previous release this one's states would not ask."""
    rows = []
    for split, by in prev["splits"].items():
        for q, c in by.items():
            share = f" ({c['no_longer_asked'] / c['rows']:.1%})" if c["rows"] else ""
            rows.append([split, q, f"{c['rows']:,}", f"{c['yes_not_surely_seen']:,}",
                         f"{c['no_not_surely_unseen']:,}", f"{c['no_longer_asked']:,}{share}"])
    return md_table(["split", "qtype", "rows", '"yes" not surely seen', '"no" not surely unseen',
                     "no longer asked"], rows, "llrrrr", True)


def episode_columns_table(docs: dict[str, str]) -> str:
    return md_table(["column", "Arrow", "meaning"],
                    ([f"`{f.name}`", READER_TYPES[f.type][0] if f.type in READER_TYPES else f.type,
                      docs.get(f.name, "")] for f in EPISODE_ARROW_SCHEMA), "lll")


def subset_table(subset: dict[str, Any]) -> str:
    """The baselines on the scene-balanced subset, per type."""
    rows = []
    for q, e in subset["qtypes"].items():
        mem = "–" if e.get("memory_best") is None else f"{e['memory_best']:.3f}"
        rows.append([f"`{q}`", f"{e['rows']:,} ({e['of']:,})", f"{e['accuracy']['scene_majority']:.3f}",
                     f"{e['text_best']:.3f}", f"{e['room_best']:.3f}", mem,
                     f"≤ {e['text_target']:.2f} / ≤ {e['room_target']:.2f}"])
    return md_table(["qtype", "rows (of)", "scene", "best text-only", "best room", "best memory",
                     "text / room target"], rows, "lrrrrrl")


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


def config_table(folder: Path) -> str:
    """One row per type of the config folder: rows per split, balance and baselines per valid split."""
    manifest = read_manifest(folder)
    audit = read_json(folder / "audit.json") if (folder / "audit.json").is_file() else {"qtypes": {}}
    with release_types(folder):
        table = counts(folder)
        splits = [s for s in QA_SPLITS if s in table]
        evals = [s for s in EVAL if s in table]
        data = {s: read_split(folder, s, ["qtype", "answer", "choices"], manifest) for s in evals}
        qtypes = list(dict.fromkeys(q for s in splits for q in table[s]))
        kinds = {q: spec(q).answers for q in qtypes}
    rows = []
    for q in qtypes:
        per_split = []
        for s in evals:
            t = data[s].filter(pc.equal(data[s].column("qtype"), q))
            per_split.append((t.column("answer").to_pylist(), t.column("choices").to_pylist()))
        entry = audit["qtypes"].get(q, {})
        cells = {s: entry.get("splits", {}).get(s, {}) for s in evals}
        targets = {cells[s].get("context", {}).get("target") for s in evals} - {None}
        scene = cells.get("valid_seen", {}).get("context", {}).get("accuracy", {}).get("scene_majority")
        rows.append([f"`{q}`", *(f"{table[s].get(q, 0):,}" for s in splits),
                     balance_cell(kinds[q], per_split),
                     _pair([cells[s].get("best") for s in evals]),
                     "–" if entry.get("target") is None else f"≤ {entry['target']:.3f}",
                     _pair([cells[s].get("context", {}).get("room_best") for s in evals]),
                     f"≤ {min(targets):.2f}" if targets else "–", "–" if scene is None else f"{scene:.3f}"])
    head = ["type", *(f"rows {s}" for s in splits), f"balance ({' / '.join(evals)})", "best text-only",
            "text target", "best room", "room target", "scene, valid_seen"]
    return md_table(head, rows, "l" + "r" * len(splits) + "lllllr", spaced=True)
