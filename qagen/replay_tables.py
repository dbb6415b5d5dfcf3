"""Where a replay folder keeps its tables, and the check that a stage's tables are there.

``<replay>/episodes/<split>.parquet`` (ingest), ``<replay>/states/<split>.parquet`` and
``<replay>/scenes/<split>.parquet`` (replay). Every stage names these paths through here.
"""

from __future__ import annotations

from pathlib import Path


class ReplayTablesMissing(FileNotFoundError):
    """The replay folder lacks a table this stage needs."""


def episodes_path(replay: str | Path, split: str) -> Path:
    return Path(replay) / "episodes" / f"{split}.parquet"


def states_path(replay: str | Path, split: str) -> Path:
    return Path(replay) / "states" / f"{split}.parquet"


def scenes_path(replay: str | Path, split: str) -> Path:
    return Path(replay) / "scenes" / f"{split}.parquet"


def require_tables(replay: str | Path, split: str) -> None:
    """Raise :class:`ReplayTablesMissing` naming the first of the split's tables that is missing."""
    for p in (episodes_path(replay, split), scenes_path(replay, split), states_path(replay, split)):
        if not p.exists():
            raise ReplayTablesMissing(f"{p} is missing; run `replay --splits {split} --out {replay}` "
                                      "(or pass --alfred for the episodes)")


__all__ = ["ReplayTablesMissing", "episodes_path", "require_tables", "scenes_path", "states_path"]
