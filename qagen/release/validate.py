"""``qagen validate``: is this folder a sound release, and (given the sources) are its answers true?

Checks, in order: the manifest against ``schemas/manifest.schema.json`` (jsonschema); each
shard's path (inside the release), checksum, row count and Arrow schema; every row against
``schemas/qa_row.schema.json``, vectorised with pyarrow.compute from the schema itself (both with
the rules of every known question type, :func:`qagen.plumbing.jsonschemas.load_schema`);
ids unique and well formed; counts and balance against the manifest, and per-type caps and
columns against the rules the release was built with (``rules.json``, or for a release made
before builds wrote one, ``qagen/data/release_rules.json``:
:func:`qagen.plumbing.releases.release_rules`); where the ``SHA256SUMS`` beside the release
lists it (``releases/``), every file, card included, against its recorded sha256.
With ``alfred``/``replay`` it re-derives every answer from its episode (:mod:`qagen.release.rederive`:
each qtype's check in :data:`qagen.corpus.qtypes.TABLE`), without any of the generator's sampling code.
Every config the manifest names (``configs``: ``<release>/extended/``) is a release-shaped folder
validated the same way, its manifest's sha256 against the one named, its problems prefixed by its name.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import orjson
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from qagen.plumbing.errors import CorruptFile, DataError
from qagen.plumbing.jsonschemas import checker as schema_checker
from qagen.plumbing.jsonschemas import load_schema
from qagen.plumbing.nogc import without_cyclic_gc
from qagen.plumbing.qtypes import names
from qagen.plumbing.releases import cap_of, named_configs, release_rules, sum_problems
from qagen.plumbing.schema import ANNOTATIONS_DIR, EVIDENCE_COLUMN, OOD_SPLIT, stored_columns
from qagen.release.configs import release_types, with_release_types

from .episodes_check import check_evidence, read_episode_shards
from .rowcheck import Report, arrow_schema_of, check_rows, row_schema_of

# Position balance is a statistical rule: only meaningful for a few hundred questions.
MIN_ROWS_FOR_POSITION = 500


# -- the release ------------------------------------------------------------------------------


def _safe(root: Path, rel: str) -> Path | None:
    if not rel or rel.startswith(("/", "\\")) or re.match(r"^[A-Za-z]:", rel) or ".." in Path(rel).parts:
        return None
    p = (root / rel).resolve()
    try:
        p.relative_to(root.resolve())
    except ValueError:
        return None
    return p


def _caps(qtypes: pa.ChunkedArray, manifest: dict[str, Any], rules: dict[str, Any]) -> pa.Array:
    """Per row the most questions of its qtype an episode may hold: the manifest's max_per_type,
    or a type's own cap below it in the release's rules."""
    most = manifest["max_per_type"]
    return pa.array([cap_of(rules, most, q) for q in qtypes.to_pylist()], pa.int64())


def _read_shard(root: Path, p: Path, sh: dict, columns: list[str], expected: pa.Schema,
                report: Report) -> tuple[pa.Table | None, bool]:
    """One shard the manifest lists, held to its checksum, row count and the release's columns:
    the table, or None (its problem reported) when it cannot be used; and whether it was unreadable."""
    if not p.is_file():
        report.add(f"{sh['path']}: missing")
        return None, False
    data = p.read_bytes()
    try:
        t = pq.read_table(pa.BufferReader(data))
    except (pa.ArrowException, OSError):
        report.add(f"{CorruptFile(p, remake=f'qagen build --replay REPLAY_DIR --out {root} --force')}")
        return None, True
    if hashlib.sha256(data).hexdigest() != sh["sha256"]:
        report.add(f"{sh['path']}: sha256 differs from the manifest")
        return None, False
    if t.num_rows != sh["rows"]:
        report.add(f"{sh['path']}: {t.num_rows} rows, manifest says {sh['rows']}")
    if t.schema.names != columns:
        report.add(f"{sh['path']}: columns {t.schema.names}, the release's rules say {columns}")
        return None, False
    if not t.schema.remove_metadata().equals(pa.schema([expected.field(c) for c in columns])):
        report.add(f"{sh['path']}: columns {t.schema.names} / types differ from qa_row.schema.json")
        return None, False
    return t, False


def _check_table(t: pa.Table, manifest: dict, rules: dict[str, Any], report: Report) -> None:
    """Cross-row rules: ids, counts and balance, either/or choices, per-episode limits."""
    qid = t.column("question_id")
    if pc.count_distinct(qid).as_py() != t.num_rows:
        dup = t.group_by("question_id").aggregate([("question_id", "count")])
        first = pc.filter(dup.column("question_id"), pc.greater(dup.column("question_id_count"), 1))[0]
        report.add(f"question_id not unique (first duplicate: {first.as_py()})")
    ep = pc.if_else(pc.equal(t.column("split"), OOD_SPLIT), OOD_SPLIT, t.column("episode_id"))
    want = pc.binary_join_element_wise(ep, t.column("qtype"), "/")
    got = pc.replace_substring_regex(qid, r"/[0-9]{2,}$", "")
    bad = pc.invert(pc.equal(want, got))
    if pc.any(bad).as_py():
        report.add(f"question_id is not {{episode_id}}/{{qtype}}/NN: {pc.filter(qid, bad)[0].as_py()}")

    yes_no, either_or, ood = names(answers="yes_no", ood=False), names(answers="either_or"), names(ood=True)
    # only the columns each rule reads are filtered (a copy of the whole table is some 200 MiB)
    eo = t.select(["question_id", "split", "qtype", "answer", "choices"]).filter(
        pc.is_in(t.column("qtype"), value_set=pa.array(either_or, pa.string())))
    if eo.num_rows:
        c0 = pc.list_element(eo.column("choices"), 0)
        c1 = pc.list_element(eo.column("choices"), 1)
        a = eo.column("answer")
        bad = pc.or_(pc.equal(c0, c1), pc.invert(pc.or_(pc.equal(a, c0), pc.equal(a, c1))))
        if pc.any(bad).as_py():
            report.add(f"either/or answer not one of two distinct choices: "
                       f"{pc.filter(eo.column('question_id'), bad)[0].as_py()}")

    # Grouped with the split as a key, the ood rows (no episode) fall in groups of their own, dropped
    # after: no copy of the rows (some 100 MiB); one thread's hash tables, not one per core.
    def per(keys: list[str]) -> pa.Table:
        g = t.group_by(["split", *keys], use_threads=False).aggregate([("question_id", "count")])
        return g.filter(pc.not_equal(g.column("split"), OOD_SPLIT))

    if pc.any(pc.not_equal(t.column("split"), OOD_SPLIT)).as_py():
        caps = per(["episode_id", "qtype"])
        over = pc.greater(caps.column("question_id_count"), _caps(caps.column("qtype"), manifest, rules))
        if pc.any(over).as_py():
            row = pc.filter(caps, over).slice(0, 1).to_pylist()[0]
            report.add(f"over the cap of {row['qtype']} (max_per_type={manifest.get('max_per_type')}): "
                       f"{row['question_id_count']} questions in episode {row['episode_id']}")
        pairs = per(["episode_id", "question", "answer"])
        rep = pc.greater(pairs.column("question_id_count"), 1)
        if pc.any(rep).as_py():
            report.add(f"(question, answer) repeated within episode "
                       f"{pc.filter(pairs.column('episode_id'), rep)[0].as_py()}")

    counts = t.group_by(["split", "qtype", "answer"]).aggregate([("question_id", "count")]).to_pylist()
    by: dict[tuple[str, str], dict[str, int]] = {}
    for r in counts:
        by.setdefault((r["split"], r["qtype"]), {})[r["answer"]] = r["question_id_count"]
    first = {}
    if eo.num_rows:
        f = pc.equal(eo.column("answer"), pc.list_element(eo.column("choices"), 0))
        ft = pa.table({"split": eo.column("split"), "qtype": eo.column("qtype"), "f": f})
        for r in ft.group_by(["split", "qtype"]).aggregate([("f", "sum"), ("f", "count")]).to_pylist():
            first[(r["split"], r["qtype"])] = (r["f_sum"], r["f_count"])
    splits = manifest.get("splits", {})
    for (split, qtype), answers in sorted(by.items()):
        n = sum(answers.values())
        m = splits.get(split, {})
        if m.get("counts", {}).get(qtype) != n:
            report.add(f"{split}/{qtype}: {n} rows, manifest says {m.get('counts', {}).get(qtype)}")
        if qtype in yes_no or qtype in ood:
            yes, no = answers.get("yes", 0), answers.get("no", 0)
            if m.get("balance", {}).get(qtype) != {"yes": yes, "no": no}:
                report.add(f"{split}/{qtype}: yes/no {yes}/{no} differ from the manifest's balance")
            if qtype in yes_no and abs(yes - no) > 0.01 * n:
                report.add(f"{split}/{qtype}: yes {yes} vs no {no}, more than 1 point apart")
        if qtype in either_or and (split, qtype) in first:
            f1, cnt = first[(split, qtype)]
            if m.get("balance", {}).get(qtype) != {"first": f1, "second": cnt - f1}:
                report.add(f"{split}/{qtype}: option positions {f1}/{cnt - f1} differ from the manifest")
            if cnt >= MIN_ROWS_FOR_POSITION and abs(f1 / cnt - 0.5) > 0.02:
                report.add(f"{split}/{qtype}: first option correct {100 * f1 / cnt:.1f}% (rule: 50 ± 2%)")
    for split, m in splits.items():
        listed = {q for q, c in m.get("counts", {}).items() if c}
        have = {q for (s, q) in by if s == split}
        for q in sorted(listed - have):
            report.add(f"{split}/{q}: manifest counts {m['counts'][q]} rows, the shards hold none")


@with_release_types
@without_cyclic_gc
def validate(path: str | Path, alfred: Any = None, replay: str | Path | None = None, *,
             check_sums: bool = True, workers: int | None = None) -> Report:
    """Check the release folder ``path`` (see the module doc). ``check_sums`` False: leave its files
    against ``SHA256SUMS`` to the caller (the release a config folder sits in checks them).
    ``workers``: the processes re-deriving the answers (None: one per core)."""
    from .rederive import run_rederive, shared_loads

    later = _Later([], [])
    with shared_loads():  # the configs re-derive from the same replay: each split loaded once
        report = _validate(Path(path), alfred, replay, check_sums, workers, later)
        # every folder's answers in one pass over the episodes, then the configs' reports joined
        run_rederive(later.plans, workers)
    for join in later.joins:
        join()
    return report


class _Later(NamedTuple):
    """What a validate run does once every folder's own files are checked: each folder's
    re-derivation (:class:`~qagen.release.rederive.Plan`; None where it cannot run, its reason
    reported), all in one pass, then each config's report joined to its release's, in order."""

    plans: list
    joins: list[Callable[[], None]]


def _validate(root: Path, alfred: Any, replay: str | Path | None, check_sums: bool, workers: int | None,
              later: _Later) -> Report:
    """The folder's checks; its re-derivation and each config's report joined to it, left in
    ``later``."""
    report = Report(str(root))
    manifest = _manifest(root, report)
    if manifest is None:
        return report
    try:
        rules = release_rules(root, manifest)
    except DataError as e:
        report.add(str(e))
        return report

    try:
        row_schema = row_schema_of(load_schema("qa_row.schema.json"), rules["columns"])
    except ValueError as e:
        report.add(f"rules: columns: {e}")
        return report
    expected = arrow_schema_of(row_schema)
    q_cols, a_cols = stored_columns(rules["columns"], rules.get("annotations", ()))
    tables, unreadable = _shards(root, manifest, rules, (q_cols, a_cols), row_schema, expected, report)
    pp = _priors(root, manifest, report)

    table = pa.concat_tables(tables) if tables else pa.Table.from_pylist([], schema=expected)
    if unreadable:  # the counts of a split with a lost shard would only repeat that it is lost
        report.add(f"counts not checked: {unreadable} shard(s) unreadable")
    else:
        _check_table(table, manifest, rules, report)
        pa.default_memory_pool().release_unused()  # the rules' temporaries: before the episodes load
    report.checked.update({"shards": len(manifest["shards"]), "rows": table.num_rows})
    episodes = read_episode_shards(root, manifest, report, _safe)
    if episodes is None and EVIDENCE_COLUMN in rules["columns"]:
        report.add(f"manifest.json: episode_shards: missing (the rows' {EVIDENCE_COLUMN} index them)")
    elif episodes is not None and report.ok:
        report.checked["episode_rows"] = episodes.num_rows
        report.checked["evidence_rows"] = check_evidence(table, episodes, report, workers)
    episodes = None  # read for the evidence check only: not held while the answers are re-derived
    sums = sum_problems(root) if check_sums else None  # a committed release: as SHA256SUMS says
    if sums is not None:
        report.checked["files_as_recorded"] = sums[0]
        for problem in sums[1]:
            report.add(problem)
    if report.ok and (alfred is not None or replay is not None):
        from qagen.corpus.priors import Priors

        from .rederive import plan_rederive

        later.plans.append(plan_rederive(table, manifest, report, alfred=alfred, replay=replay,
                                   priors=Priors.load(pp)))
    del table, tables
    for name, entry in sorted(named_configs(manifest).items()):
        _validate_config(root, name, entry, replay, report, workers, later)
    return report


def _manifest(root: Path, report: Report) -> dict | None:
    """The release's manifest.json, or None (and why, in ``report``) when it is missing, not JSON or
    not as its schema says."""
    mpath = root / "manifest.json"
    if not mpath.is_file():
        report.add(f"{mpath}: missing (an unfinished build, or not a release folder)")
        return None
    try:
        manifest = orjson.loads(mpath.read_bytes())
    except orjson.JSONDecodeError as e:
        report.add(f"{mpath}: invalid JSON ({e})")
        return None
    checker = schema_checker(load_schema("manifest.schema.json"))
    for err in sorted(checker.iter_errors(manifest), key=lambda e: [str(p) for p in e.absolute_path]):
        report.add(f"manifest.json: {'/'.join(map(str, err.absolute_path)) or '<root>'}: {err.message[:200]}")
    return manifest if report.ok else None


def _shards(root: Path, manifest: dict, rules: dict, cols: tuple, row_schema: dict, expected: pa.Schema,
            report: Report) -> tuple[list[pa.Table], int]:
    """Every listed shard read (joined with its annotation shard when the rules move columns
    there) and checked row by row; the tables and how many shards could not be read. A shard
    file the manifest does not list is a problem too."""
    q_cols, a_cols = cols
    paired = {sh["path"]: sh for sh in manifest.get("annotation_shards", [])}
    if bool(a_cols) != ("annotation_shards" in manifest):
        why = (f"missing (the release's rules move {', '.join(a_cols[1:])} there)" if a_cols
               else "listed, but the release's rules name no annotations")
        report.add(f"manifest.json: annotation_shards: {why}")
    tables, listed, unreadable = [], set(), 0
    for sh in manifest["shards"]:
        p = _safe(root, sh["path"])
        if p is None:
            report.add(f"shard path {sh['path']!r} escapes the release folder")
            continue
        listed.add(p)
        ash = paired.get(f"{ANNOTATIONS_DIR}/{sh['path']}")
        ap = _safe(root, ash["path"]) if ash is not None and ash["split"] == sh["split"] else None
        listed.add(ap)
        t, corrupt = _read_shard(root, p, sh, q_cols, expected, report)
        unreadable += corrupt
        if t is None:
            continue
        if a_cols:  # the same rows' analysis columns, annotations/<shard path>
            if ap is None:
                report.add(f"{sh['path']}: no annotation shard {ANNOTATIONS_DIR}/{sh['path']} listed")
                unreadable += 1
                continue
            a, corrupt = _read_shard(root, ap, ash, a_cols, expected, report)
            unreadable += corrupt
            if a is None:
                continue
            if not a.column("question_id").equals(t.column("question_id")):
                report.add(f"{ash['path']}: question_id is not {sh['path']}'s, row for row")
                unreadable += 1
                continue
            t = pa.table({c: (a if c in a_cols[1:] else t).column(c) for c in rules["columns"]})
        wrong = pc.not_equal(t.column("split"), sh["split"])
        if pc.any(wrong).as_py():
            report.add(f"{sh['path']}: rows of split {pc.filter(t.column('split'), wrong)[0]} in a "
                       f"{sh['split']} shard")
        qid = t.column("question_id")
        if t.num_rows > 1 and pc.any(pc.greater(qid[:-1], qid[1:])).as_py():
            report.add(f"{sh['path']}: rows not sorted by question_id")
        check_rows(t, row_schema, report, sh["path"])
        tables.append(t)
    if len(paired) != len(manifest["shards"]) and a_cols:
        report.add(f"manifest.json: annotation_shards: {len(paired)} listed for "
                   f"{len(manifest['shards'])} shards")
    for stray in sorted([*root.glob("*/part-*.parquet"), *root.glob(f"{ANNOTATIONS_DIR}/*/part-*.parquet")]):
        if stray.resolve() not in listed:
            report.add(f"{stray.relative_to(root)}: a shard the manifest does not list")
    return tables, unreadable


def _priors(root: Path, manifest: dict, report: Report) -> Path | None:
    """The priors file the manifest names, checked against its sha256."""
    pri = manifest["inputs"]["priors"]
    pp = _safe(root, pri["path"])
    if pp is None or not pp.is_file():
        report.add(f"priors {pri['path']!r}: missing or outside the release")
    elif hashlib.sha256(pp.read_bytes()).hexdigest() != pri["sha256"]:
        report.add(f"{pri['path']}: sha256 differs from the manifest")
    return pp


def _validate_config(root: Path, name: str, entry: dict[str, str], replay: str | Path | None,
                     report: Report, workers: int | None, later: _Later) -> None:
    """A config the release carries: its manifest as named, then the folder as a release (re-derived
    from ``replay`` where given: the release's own re-derivation has ingested the sources already),
    its problems joined to ``report`` once re-derived (``later``)."""
    p = _safe(root, entry["path"])
    if p is None or not p.is_file():
        report.add(f"manifest.json: configs/{name}: {entry['path']!r} missing or outside the release")
        return
    own = [] if hashlib.sha256(p.read_bytes()).hexdigest() == entry["sha256"] else [
        f"{entry['path']}: sha256 differs from the one manifest.json names (configs/{name})"]
    with release_types(p.parent):  # the release's own check covers its files
        sub = _validate(p.parent, None, replay, False, workers, later)

    def join() -> None:
        for problem in own:
            report.add(problem)
        for problem in sub.problems:
            report.add(f"{name}: {problem}")
        report.n_problems += sub.n_problems - len(sub.problems)
        report.checked[f"{name}"] = sub.checked

    later.joins.append(join)


__all__ = ["Report", "arrow_schema_of", "check_rows", "load_schema", "row_schema_of", "validate"]

