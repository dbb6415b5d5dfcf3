"""The audit's rows: a split's question rows read once as Arrow, with the columns the baselines
and the panels read, and turned into pandas where a baseline fits or scores them (the train
split one type at a time: whole, in pandas, it held a Python object per list cell)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

from qagen.plumbing.fileio import decoded
from qagen.plumbing.qtypes import names, spec

from .audit_context import with_rooms
from .audit_panels import panel_columns
from .stats import ReleaseError, read_split

_COLUMNS = ("qtype", "question", "answer", "choices", "scene")
# Columns of few distinct values, kept as Arrow dictionaries while the train split is held (some
# 80 MiB less), decoded where rows become pandas.
_FEW_VALUES = ("split", "episode_id", "qtype", "answer", "task_path", "scene", "task_type", "category")


class AuditError(ReleaseError):
    """The release cannot be audited (missing split, no train rows for a type, ...)."""


def read_rows(release: Path, split: str, manifest: dict) -> pa.Table:
    """The split's rows, with the audit's and the panels' columns, as Arrow: compact, where the same
    rows in pandas hold a Python object per list cell (the train split is turned into pandas one
    qtype at a time, and never copied whole)."""
    extra = [c for c in panel_columns(release, split, manifest) if c not in _COLUMNS]
    t = read_split(release, split, [*_COLUMNS, *extra], manifest)
    for c in _FEW_VALUES:
        if c in t.column_names:  # one chunk, so one dictionary (a group-by cannot unify several)
            t = t.set_column(t.column_names.index(c), c, t.column(c).combine_chunks().dictionary_encode())
    for q in sorted(pc.unique(t.column("qtype")).to_pylist()):
        try:
            spec(q)
        except KeyError as e:  # a type the audit cannot judge is an error, not a row left out
            raise AuditError(f"{release / split}: column qtype: {e.args[0]}") from e
    return t


def questions_of(t: pa.Table) -> pa.Table:
    """The rows of question types (not the summaries)."""
    return t.filter(pc.is_in(t.column("qtype"), pa.array(names(question=True))))


def frame_of(t: pa.Table, release: Path, split: str, manifest: dict) -> pd.DataFrame:
    t = decoded(t)
    try:
        return with_rooms(t.to_pandas(), manifest.get("rooms"))
    except ValueError as e:  # the context baselines need every question row's room type
        raise AuditError(f"{release / split}: column scene: {e}") from e


def load_rows(release: Path, split: str, manifest: dict) -> pd.DataFrame:
    """A split's question rows as pandas, each with its room type."""
    return frame_of(questions_of(read_rows(release, split, manifest)), release, split, manifest)



__all__ = ["AuditError", "frame_of", "load_rows", "questions_of", "read_rows"]
