"""What ``qagen score`` is given: a predictions file read into rows (:func:`read_predictions`), and
the check that they were made for this release (:func:`check_origin`, :class:`ForeignPredictions`;
see :mod:`qagen.evaluate.score`)."""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import orjson
import pyarrow as pa
import pyarrow.parquet as pq

from qagen.plumbing.errors import DataError, UsageError
from qagen.release.configs import config_folders
from qagen.release.stats import read_manifest, read_split, release_splits

from .prompts import release_fingerprint

COLUMN = {"valid_seen": "seen", "valid_unseen": "unseen", "train": "train"}


class ForeignPredictions(DataError):
    """Predictions made for another release: another fingerprint, or other questions under its ids."""


def _text(pred: Any, where: str) -> str:
    """A prediction as text: a JSON number (a count) is its digits; null is the empty answer."""
    if pred is None:
        return ""
    if isinstance(pred, str):
        return pred
    if isinstance(pred, int) and not isinstance(pred, bool):
        return str(pred)
    if isinstance(pred, float) and pred.is_integer():
        return str(int(pred))
    raise DataError(f"{where}: prediction must be a string or a whole number, got {type(pred).__name__}")


def read_predictions(path: str | os.PathLike) -> list[dict[str, Any]]:
    """A predictions file as rows ``{question_id, prediction, column, line}`` in file order.

    ``.jsonl`` / ``.json`` (one object a line), ``.csv`` (a header row) or ``.parquet``; a null
    prediction is the empty answer. Errors name the file and the line (or row)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: predictions file not found")
    suffix = path.suffix.lower()
    if suffix == ".parquet":
        try:
            records = pq.read_table(path).to_pylist()
        except (pa.ArrowException, OSError) as e:
            raise DataError(f"{path}: unreadable Parquet ({e})") from e
        where = "row"
    elif suffix == ".csv":
        with path.open(newline="", encoding="utf-8") as f:
            records = list(csv.DictReader(f))
        where = "line"
    elif suffix in (".jsonl", ".json", ".ndjson"):
        records = []
        for n, line in enumerate(path.read_bytes().splitlines(), 1):
            if not line.strip():
                continue
            try:
                rec = orjson.loads(line)
            except orjson.JSONDecodeError as e:
                raise DataError(f"{path}: line {n}: not JSON ({e})") from e
            if not isinstance(rec, dict):
                raise DataError(f"{path}: line {n}: expected an object with question_id and prediction")
            records.append(rec | {"_line": n})
        where = "line"
    else:
        raise UsageError(f"{path}: unknown predictions format {suffix or '(no suffix)'!r}; "
                         "expected .jsonl, .csv or .parquet")
    out = []
    for k, rec in enumerate(records):
        n = rec.get("_line", k + (2 if suffix == ".csv" else 1))  # CSV: line 1 is the header
        for field in ("question_id", "prediction"):
            if field not in rec:
                raise DataError(f"{path}: {where} {n}: field {field!r} missing")
        qid, pred = rec["question_id"], rec["prediction"]
        if not isinstance(qid, str) or not qid:
            raise DataError(f"{path}: {where} {n}: question_id must be a non-empty string")
        text = _text(pred, f"{path}: {where} {n}")
        column = rec.get("column") or COLUMN.get(rec.get("split") or "") or None
        row = {"question_id": qid, "prediction": text, "column": column, "line": n}
        for field in ("release", "question"):  # what the predictions say of their origin
            if isinstance(rec.get(field), str) and rec[field]:
                row[field] = rec[field]
        out.append(row)
    return out


def plural(k: int, noun: str) -> str:
    return f"{k:,} {noun}" + ("" if k == 1 else "s")


def _where(source, p: Mapping[str, Any]) -> str:
    line = f"line {p['line']}" if p.get("line") is not None else p["question_id"]
    return f"{source}: {line}" if source is not None else line


def check_origin(release: str | os.PathLike, predictions: Sequence[Mapping[str, Any]],
                 source: str | os.PathLike | None = None) -> None:
    """Raise :class:`ForeignPredictions` when a prediction carries another release's fingerprint,
    or a question the release asks otherwise under its id (module doc); silent otherwise."""
    folders = [Path(release), *config_folders(release).values()]
    ours = {release_fingerprint(f): f for f in folders}
    foreign = [p for p in predictions if p.get("release") and p["release"] not in ours]
    head = f"{source}: " if source is not None else ""
    if foreign:
        p = foreign[0]
        raise ForeignPredictions(
            f"{head}{plural(len(foreign), 'prediction')} of {len(predictions):,} were made for another "
            "release "
            f"({_where(None, p)}: release {p['release'][:19]}…), not {release} "
            f"({release_fingerprint(release)[:19]}…); score them against the release their prompts came from")
    asked = [p for p in predictions if p.get("question")]
    if not asked:
        return
    questions: dict[str, str] = {}
    for folder in folders:
        m = read_manifest(folder)
        for split in release_splits(folder, m):
            t = read_split(folder, split, ["question_id", "question"], m).to_pydict()
            questions.update(zip(t["question_id"], t["question"], strict=True))
    other = [p for p in asked if p["question_id"] in questions
             and " ".join(p["question"].split()) != " ".join(questions[p["question_id"]].split())]
    if other:
        p = other[0]
        raise ForeignPredictions(
            f"{head}{plural(len(other), 'prediction')} of {len(predictions):,} name a question that "
            f"{release} "
            f"asks otherwise under the same id, e.g. {_where(None, p)}, {p['question_id']}: "
            f"{p['question']!r}, here {questions[p['question_id']]!r}; predictions for another release?")
