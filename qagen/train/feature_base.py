"""What every feature source is (:class:`FeatureSource`), the window pooling that caps an
episode's frames, and the replay's per-state columns that the symbolic sources read."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from qagen.sources.replay_tables import states_path


class FeatureMissing(LookupError):
    """No features for an episode; the trainer skips that episode and records why."""


def select_frames(feats: np.ndarray, max_frames: int, pool: str) -> np.ndarray:
    """Cap ``[T, ...]`` at ``max_frames`` frames by window pooling (see the module doc)."""
    t = feats.shape[0]
    if t == 0:
        raise FeatureMissing("no frames")
    if t <= max_frames:
        return feats
    bounds = np.linspace(0, t, max_frames + 1).round().astype(int)
    if pool == "max":
        return np.stack([feats[a:b].max(axis=0) for a, b in zip(bounds[:-1], bounds[1:], strict=True)])
    if pool == "pick":
        return feats[bounds[:-1]]
    raise ValueError(f"unknown frame pool {pool!r}")


class FeatureSource:
    kind: str
    shape: tuple[int, int, int]
    tokens = False  # True: ``frames`` gives the episode as words, embedded like the question's

    def frames(self, split: str, episode_id: str, task_path: str = "") -> np.ndarray:
        raise NotImplementedError

    def check(self, split: str, episode_id: str, task_path: str = "") -> None:
        """Raise FeatureMissing when the episode has no features (cheaper than ``frames``)."""
        self.frames(split, episode_id, task_path)

    def describe(self) -> dict[str, Any]:
        """What a checkpoint stores to rebuild this source (shape plus any vocabulary)."""
        return {"kind": self.kind, "shape": list(self.shape)}




def read_states(replay: str | Path, split: str) -> dict[str, tuple[list[str], list[list[str]]]]:
    """episode_id → (actions, visible_types), in state order."""
    cols = _read_state_columns(replay, split, ["action", "visible_types"])
    return {e: (v[0], v[1]) for e, v in cols.items()}


def read_instances(replay: str | Path, split: str) -> dict[str, list[list[str]]]:
    """episode_id → per state, the ids of the object instances in view (``visible_object_ids``),
    the per-instance visibility the extended types' "surely seen" is read from
    (:mod:`qagen.corpus.extended.detail`)."""
    return {e: v[0] for e, v in _read_state_columns(replay, split, ["visible_object_ids"]).items()}


def _read_state_columns(replay: str | Path, split: str, columns: list[str]) -> dict[str, list[list]]:
    """episode_id → one list per column, in state order (list columns as lists, nulls as [])."""
    path = states_path(replay, split)
    if not path.exists():
        raise FileNotFoundError(f"{path}: replay states table not found (pass --replay)")
    cols = ["episode_id", "state_idx", *columns]
    schema_names = pq.read_schema(path).names
    for c in cols:
        if c not in schema_names:
            raise ValueError(f"{path}: column {c!r} missing")
    d = pq.read_table(path, columns=cols).to_pydict()
    order = sorted(range(len(d["episode_id"])), key=lambda i: (d["episode_id"][i], d["state_idx"][i]))
    out: dict[str, list[list]] = {}
    for i in order:
        per = out.setdefault(d["episode_id"][i], [[] for _ in columns])
        for lst, c in zip(per, columns, strict=True):
            v = d[c][i]
            lst.append(list(v or []) if c != "action" else v)
    return out
