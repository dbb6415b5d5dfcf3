"""Where a replay folder keeps its tables, and the check that a stage's tables are there.

``<replay>/episodes/<split>.parquet`` (ingest), ``<replay>/states/<split>.parquet`` and
``<replay>/scenes/<split>.parquet`` (replay). Every stage names these paths through here.
"""

from __future__ import annotations

from pathlib import Path

from qagen.plumbing.fileio import read_json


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


def replay_model_version(replay: str | Path, split: str) -> str | None:
    """The replay model version the split's tables were made with (replay/README.md): the states
    stamp's ``replay_model_version``, else the distinct ``model_version`` of the scenes' ok rows
    (comma-joined), else None (a replay older than the field)."""
    stamp = states_path(replay, split).with_suffix(".json")
    if stamp.is_file() and read_json(stamp).get("replay_model_version"):
        return str(read_json(stamp)["replay_model_version"])
    import pyarrow.parquet as pq

    path = scenes_path(replay, split)
    if "model_version" not in pq.read_schema(path).names:
        return None
    t = pq.read_table(path, columns=["model_version", "status"]).to_pydict()
    found = sorted({v for v, s in zip(t["model_version"], t["status"], strict=True) if s == "ok" and v})
    return ",".join(found) or None


__all__ = ["ReplayTablesMissing", "episodes_path", "replay_model_version", "require_tables", "scenes_path",
           "states_path"]
