"""``qagen score``: anyone's predictions for a release, graded like the paper's tables.

A prediction is ``question_id`` and ``prediction`` (JSON Lines, CSV or Parquet; a number is
read as its digits, ``2`` as ``"2"``), and for an ``ood`` question optionally ``column``
(``seen`` / ``unseen``: the valid split whose episode it was asked beside; ``split`` =
``valid_seen`` / ``valid_unseen`` says the same). The release holds the answers; the scorer joins
them by id, so nothing but the id and the text is trusted.

Predictions for another release are refused before anything is scored
(:class:`ForeignPredictions`, one line, no table), by what they carry of their origin (``qagen
prompts`` writes both into every prompt, and its readers into every prediction):

- ``release``: the fingerprint of the release the prompts came from
  (:func:`qagen.evaluate.prompts.release_fingerprint`); it must be this release's or that of a
  config it carries;
- ``question``: the question asked; under the same id the release must ask the same question
  (white space aside). Ids are reused across releases for other questions.

Which predictions count:

- the *scored splits* are ``splits`` when given, else every split a known prediction belongs to;
- each question of a scored split is expected once (an ``ood`` question once per column its
  predictions use); a *missing* one is left out of every mean: a partial submission is scored on
  what it covers, and the report says how much that is (``coverage``);
- a *duplicate* (the same question, and column, twice) keeps its first prediction in file order;
- an *unknown* prediction names no question of the release (or an episode question with a column
  that is not its split's) and is ignored.

The questions of a config the release carries (``<release>/extended/``, named in its manifest) are
the release's too, scored with their own types, and expected only when some prediction names one
of them: a submission for the nine types alone is scored as before; the config folder itself
(``--release <release>/extended``) is a release of its own and scores alike.

Each config's rows keep their own categories: the rows of a carried config are grouped as
``category:<config>:<category>`` (``all extended temporal``), so adding them to a file leaves the
nine's rows and categories as they were.

Each kind of problem is one line in ``problems`` (:func:`problem_lines`); the CLI exits 3 when
there is any (``qagen score --help``). The metrics are :mod:`qagen.evaluate.metrics`'s, the one
definition ``qagen eval`` uses too (``qagen eval`` scores its predictions through :func:`score`).

Tables: ``scores`` (Table 1: exact match per type and category, unigram precision, ROUGE, BLEU,
column → qtype → metrics), ``ood`` (Table 4), ``error_overlap`` (Table 2, :func:`error_overlap`,
with the release's alias table, :mod:`qagen.evaluate.aliases`), ``baselines`` (the release's
``audit.json``: best text-only, room and scene baseline per type and split) and ``subsets``
(each named subset of the release, scored alone: :mod:`qagen.release.subsets`).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from qagen.plumbing.errors import DataError, UsageError
from qagen.plumbing.fileio import read_json
from qagen.plumbing.qtypes import SPECS, order
from qagen.plumbing.schema import OOD_SPLIT
from qagen.plumbing.text import type_words, words_of_type
from qagen.release.configs import carried_types, config_folders
from qagen.release.holdout import summary_mentions
from qagen.release.stats import read_manifest, read_split, release_splits
from qagen.release.subsets import read_subset, subset_names

from .aliases import ALIASES_FILE, read_aliases
from .metrics import exact_match, missing_metrics, normalize, score_predictions
from .predictions import COLUMN, ForeignPredictions, check_origin, plural, read_predictions

OOD_COLUMNS = ("seen", "unseen")
SPLIT_ORDER = ("train", "valid_seen", "valid_unseen", OOD_SPLIT)
NO_EPISODE = "none"  # the column of an ood prediction that names no episode
REF_COLUMNS = ["question_id", "split", "episode_id", "qtype", "category", "answer", "objects"]
EXAMPLES = 3  # ids quoted per problem line
KEPT = 20  # ids kept per kind of problem in the report


def read_references(release: str | os.PathLike, splits: Iterable[str],
                    manifest: dict | None = None) -> dict[str, dict[str, Any]]:
    """question_id → its release row (the columns the scorer needs), for ``splits``."""
    out: dict[str, dict[str, Any]] = {}
    for split in splits:
        for r in read_split(release, split, REF_COLUMNS, manifest).to_pylist():
            out[r["question_id"]] = r
    return out


def _key_column(split: str, column: str | None) -> str | None:
    """The column a prediction of a ``split`` question is scored in, None when ``column`` cannot be its."""
    if split == OOD_SPLIT:
        if column is None:
            return NO_EPISODE
        return column if column in OOD_COLUMNS else None
    own = COLUMN.get(split, split)
    return own if column in (None, own) else None


def question_splits(release: str | os.PathLike, manifest: dict | None = None) -> dict[str, str]:
    """question_id → split, for every question of the release (one column read per split)."""
    out: dict[str, str] = {}
    for split in release_splits(release, manifest):
        out.update(dict.fromkeys(read_split(release, split, ["question_id"], manifest)
                                 .column("question_id").to_pylist(), split))
    return out


def score(
    release: str | os.PathLike,
    predictions: Sequence[Mapping[str, Any]],
    splits: Sequence[str] | None = None,
    subset: str | None = None,
    source: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Score ``predictions`` (mappings with question_id, prediction and optionally column,
    release, question) against ``release`` (see the module doc). ``subset``: score only the
    questions of that named subset. ``source``: the predictions' file, named in errors.
    Raises :class:`ForeignPredictions` for predictions made for another release."""
    with carried_types(release):  # the types of a config folder, or of the configs a release carries
        return _score(release, predictions, splits, subset, source)


def _carried(release, predictions) -> list[tuple[str, Path, dict]]:
    """(name, folder, manifest) of each config the release carries that some prediction names a
    question of."""
    ids = {p["question_id"] for p in predictions}
    used = []
    for name, folder in config_folders(release).items():
        m = read_manifest(folder)
        if ids & question_splits(folder, m).keys():
            used.append((name, folder, m))
    return used


def _score(release, predictions, splits, subset, source) -> dict[str, Any]:
    manifest = read_manifest(release)
    check_origin(release, predictions, source)
    carried = _carried(release, predictions)
    present = release_splits(release, manifest)
    if splits is not None:
        bad = [s for s in splits if s not in present]
        if bad:
            raise UsageError(f"--splits: {', '.join(bad)} not in {release} (it has {', '.join(present)})")
    only = read_subset(release, subset) if subset else None
    split_of = question_splits(release, manifest)
    for _, folder, m in carried:
        split_of.update(question_splits(folder, m))
    given: dict[tuple[str, str], str] = {}  # (question_id, column) → prediction, first one kept
    duplicate: list[str] = []
    unknown: list[str] = []
    for p in predictions:
        split = split_of.get(p["question_id"])
        col = _key_column(split, p.get("column")) if split is not None else None
        if col is None:
            unknown.append(p["question_id"] + (f" (column {p['column']})" if p.get("column") else ""))
            continue
        key = (p["question_id"], col)
        if key in given:
            duplicate.append(p["question_id"])
            continue
        given[key] = p["prediction"]
    scored = list(splits) if splits is not None else [
        s for s in present if any(split_of[q] == s for q, _ in given)]
    if only is not None:
        foreign = sorted(only - split_of.keys())
        if foreign:
            raise DataError(f"subset {subset!r} of {release} names questions the release lacks, e.g. "
                            f"{foreign[0]}")
    refs = read_references(release, scored, manifest)
    for name, folder, m in carried:  # a carried config's rows keep categories of their own
        refs.update({q: {**r, "config": name} for q, r in
                     read_references(folder, [s for s in scored if s in m["splits"]], m).items()})
    expected = _expected(refs, given, only)
    rows = [{**refs[q], "column": c, "prediction": given[(q, c)]}
            for q, c in sorted(expected & given.keys(), key=lambda k: (refs[k[0]]["split"], k[1], k[0]))]
    outside = len(given) - len(rows)  # known questions of a split (or subset) not scored
    missing = [f"{q} ({c})" if refs[q]["split"] == OOD_SPLIT else q
               for q, c in sorted(expected - given.keys())]
    report: dict[str, Any] = {
        "release": str(release),
        "splits": scored,
        "subset": subset,
        "coverage": _coverage(expected, given, refs),
        # counts, and the first ids of each kind (a sampled evaluation misses thousands)
        "problems": {"missing": len(missing), "duplicate": len(duplicate), "unknown": len(unknown),
                     "outside": outside,
                     "examples": {"missing": missing[:KEPT], "duplicate": duplicate[:KEPT],
                                  "unknown": unknown[:KEPT]}},
    }
    aliases = read_aliases(release)
    report["aliases"] = (str(Path(release) / ALIASES_FILE) if (Path(release) / ALIASES_FILE).is_file()
                         else str(Path(release).parent / ALIASES_FILE) if aliases is not None else None)
    report.update(tables(rows, aliases))
    if missing_metrics() and any(_category(r["qtype"]) == "summary" for r in rows):
        report["missing_metrics"] = missing_metrics()
    report["baselines"] = baselines(release, scored)
    for _, folder, _m in carried:  # a config's own audit.json: its types, none of the release's
        for col, cells in baselines(folder, scored).items():
            report["baselines"].setdefault(col, {}).update(cells)
    if subset is None:
        report["subsets"] = {}
        for name in subset_names(release):
            ids = read_subset(release, name)
            part = [r for r in rows if r["question_id"] in ids]
            want = _expected(refs, given, ids)
            report["subsets"][name] = {"coverage": _coverage(want, given, refs), **tables(part, aliases)}
    return report


def _expected(refs, given, only) -> set[tuple[str, str]]:
    """The (question_id, column) keys due: every question of ``refs`` (the scored splits) in
    ``only`` when given; an ood question once per column its predictions use."""
    ood_cols = sorted({c for (q, c) in given if q in refs and refs[q]["split"] == OOD_SPLIT}) or [NO_EPISODE]
    out: set[tuple[str, str]] = set()
    for q, r in refs.items():
        if only is not None and q not in only:
            continue
        if r["split"] == OOD_SPLIT:
            out |= {(q, c) for c in ood_cols}
        else:
            out.add((q, COLUMN.get(r["split"], r["split"])))
    return out


def _coverage(expected, given, refs) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for q, c in sorted(expected):
        split = refs[q]["split"]
        cell = out.setdefault(split, {"expected": 0, "scored": 0})
        cell["expected"] += 1
        cell["scored"] += (q, c) in given
    for cell in out.values():
        cell["share"] = cell["scored"] / cell["expected"] if cell["expected"] else 0.0
    order = {s: i for i, s in enumerate(SPLIT_ORDER)}
    return dict(sorted(out.items(), key=lambda kv: (order.get(kv[0], len(order)), kv[0])))


def tables(rows: Sequence[Mapping[str, Any]],
           aliases: Mapping[str, Sequence[str]] | None = None) -> dict[str, Any]:
    """Tables 1, 4 and 2 of ``rows`` (the joined rows, in (split, column, question_id) order);
    ``aliases``: Table 2's words per type (:func:`error_overlap`)."""
    return {
        "scores": score_predictions([r for r in rows if r["split"] != OOD_SPLIT]),
        "ood": score_predictions([r for r in rows if r["split"] == OOD_SPLIT]),
        "error_overlap": error_overlap(rows, aliases),
    }


def _category(qtype: str) -> str:
    return SPECS[qtype].category if qtype in SPECS else "?"


def present_objects(row: Mapping[str, Any]) -> list[str]:
    """The object types a row's answer says were there, by its type's kind of answers
    (:mod:`qagen.plumbing.qtypes`): a yes/no "yes" row's types, an either/or row's answered option;
    rows without ``objects``, and "no" answers, name none."""
    objects = list(row.get("objects") or ())
    kind = SPECS[row["qtype"]].answers if row["qtype"] in SPECS else None
    if not objects or kind not in ("yes_no", "either_or"):
        return []
    if kind == "yes_no":
        return objects if normalize(row["answer"]) == "yes" else []
    return [t for t in objects if words_of_type(t) == normalize(row["answer"])]


def error_overlap(rows: Sequence[Mapping[str, Any]],
                  aliases: Mapping[str, Sequence[str]] | None = None) -> dict[str, dict[str, Any]]:
    """Table 2, per column and question type: do the objects a type's answers miss go missing
    from the predicted long summary of the same episode too?

    An *object* is an (episode, type) pair from a row whose answer says the type was there
    (:func:`present_objects`), in an episode whose long summary was predicted, and whose reference
    long summary names the type (:func:`qagen.release.holdout.summary_mentions` over the type's
    words in ``aliases``, the release's ``aliases.json``, else
    :func:`qagen.plumbing.text.type_words`): an object the reference summary leaves out is no
    miss of the summary. It is *missed by the type* when a row of the type naming it was answered
    wrong (exact match), *answered* when every such row was right. ``overlap`` is the share of the
    missed objects the predicted summary does not name either; ``base`` the same share among the
    answered ones, the rate to compare it with (errors that go together make ``overlap`` > ``base``)."""
    summary: dict[tuple[str, str], tuple[str, str]] = {}
    for r in rows:
        if r["qtype"] == "long_summary":
            summary[(r["column"], r["episode_id"])] = (r["prediction"], r["answer"])
    verdict: dict[tuple[str, str, str, str], bool] = {}  # (column, qtype, episode, type) → all right
    for r in rows:
        if _category(r["qtype"]) == "summary" or (r["column"], r["episode_id"]) not in summary:
            continue
        right = exact_match(r["prediction"], r["answer"])
        for t in present_objects(r):
            k = (r["column"], r["qtype"], r["episode_id"], t)
            verdict[k] = verdict.get(k, True) and right
    counts: dict[tuple[str, str], list[int]] = {}  # [missed, missed too, answered, summary misses]
    for (col, qtype, ep, t), right in sorted(verdict.items()):
        pred, ref = summary[(col, ep)]
        words = aliases[t] if aliases is not None and t in aliases else type_words(t)
        if not summary_mentions(ref, words):
            continue
        c = counts.setdefault((col, qtype), [0, 0, 0, 0])
        lost = not summary_mentions(pred, words)
        c[0 if not right else 2] += 1
        c[1 if not right else 3] += lost
    out: dict[str, dict[str, Any]] = {}
    rank = {q: i for i, q in enumerate(order({q for _, q in counts}))}
    for (col, qtype), (m, mm, a, am) in sorted(counts.items(), key=lambda kv: (kv[0][0], rank[kv[0][1]])):
        cell: dict[str, Any] = {"missed": m, "missed_by_summary_too": mm, "answered": a,
                                "answered_missed_by_summary": am}
        if m:
            cell["overlap"] = mm / m
        if a:
            cell["base"] = am / a
        out.setdefault(col, {})[qtype] = cell
    return out


def baselines(release: str | os.PathLike, splits: Iterable[str]) -> dict[str, dict[str, Any]]:
    """column → qtype → the release's audit baselines: best text-only (``text``), best room
    (``room``) and the scene majority (``scene``), accuracies in [0, 1] ({} without audit.json)."""
    path = Path(release) / "audit.json"
    if not path.is_file():
        return {}
    audit = read_json(path)
    out: dict[str, dict[str, Any]] = {}
    for qtype, q in sorted(audit.get("qtypes", {}).items()):
        for split in splits:
            cell = q.get("splits", {}).get(split)
            if not cell:
                continue
            ctx = cell.get("context") or {}
            b = {"text": cell.get("best"), "text_baseline": cell.get("best_baseline"),
                 "room": ctx.get("room_best"), "room_baseline": ctx.get("room_best_baseline"),
                 "scene": (ctx.get("accuracy") or {}).get("scene_majority")}
            b = {k: v for k, v in b.items() if v is not None}
            out.setdefault(COLUMN.get(split, split), {})[qtype] = b
    return out


def problem_lines(report: Mapping[str, Any]) -> list[str]:
    """One line per kind of problem the predictions have (none: an empty list)."""
    p, lines = report["problems"], []

    def eg(kind: str) -> str:
        ids = p["examples"][kind]
        return ", ".join(ids[:EXAMPLES]) + (", …" if p[kind] > EXAMPLES else "")

    cov = report["coverage"]
    want = sum(c["expected"] for c in cov.values())
    got = sum(c["scored"] for c in cov.values())
    if p["missing"]:
        per = ", ".join(f"{s} {c['expected'] - c['scored']:,}" for s, c in cov.items()
                        if c["scored"] < c["expected"])
        lines.append(f"missing: {p['missing']:,} of {want:,} questions have no prediction ({per}), "
                     f"e.g. {eg('missing')}; scored on the {got:,} covered "
                     f"({100 * got / max(want, 1):.1f} %)")
    if p["duplicate"]:
        lines.append(f"duplicate: {plural(p['duplicate'], 'prediction')} repeat a question already "
                     "predicted, "
                     f"e.g. {eg('duplicate')}; the first prediction of each question is scored")
    if p["unknown"]:
        lines.append(f"unknown: {plural(p['unknown'], 'prediction')} name no question of "
                     f"{report['release']}, "
                     f"e.g. {eg('unknown')}; ignored")
    return lines


def score_file(path: str | os.PathLike, release: str | os.PathLike,
               splits: Sequence[str] | None = None, subset: str | None = None) -> dict[str, Any]:
    """:func:`score` over a predictions file (:func:`read_predictions`)."""
    preds = read_predictions(path)
    report = score(release, preds, splits=splits, subset=subset, source=path)
    if not any(c["scored"] for c in report["coverage"].values()):
        raise DataError(f"{path}: no prediction names a question of {release}"
                        + (f" in {', '.join(report['splits'])}" if report["splits"] else ""))
    report["predictions"] = str(path)
    # nothing in such a file says which release it was made for (module doc): the CLI says so
    report["origin_checked"] = any(p.get("release") or p.get("question") for p in preds)
    return report


__all__ = ["COLUMN", "NO_EPISODE", "ForeignPredictions", "baselines", "check_origin", "error_overlap",
           "present_objects", "problem_lines",
           "question_splits", "read_predictions", "read_references", "score", "score_file", "tables"]
