"""What the robot saw: per-episode object visibility from the replay tables.

Reads ``<replay>/states/<split>.parquet`` (one row a state, ``visible_types`` per state) and
``<replay>/scenes/<split>.parquet`` (the scene inventory and replay status per episode).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from .fileio import read_parquet
from .replay_tables import ReplayTablesMissing, scenes_path, states_path


@dataclass(frozen=True)
class Visibility:
    episode_id: str
    seen: frozenset[str]  # AI2-THOR types visible in at least one state
    scene: frozenset[str]  # every type in the scene's inventory
    backend: str = ""
    status: str = "ok"  # "ok" | "quarantined"
    reason: str = ""

    @property
    def known_types(self) -> tuple[str, ...]:
        return tuple(sorted(self.seen | self.scene))


def _seen_by_episode(states: pa.Table) -> dict[str, set[str]]:
    """episode_id → the types visible in any of its states. ``episode_id`` and the
    ``visible_types`` elements are dictionary-encoded, so the (episode, type) pairs are
    de-duplicated as integer codes, never as strings (a full train split has ~10^6 states)."""
    states = states.unify_dictionaries().combine_chunks()
    if not states.num_rows:
        return {}
    eid, lists = states.column("episode_id").chunk(0), states.column("visible_types").chunk(0)
    types = lists.flatten()  # the list elements (offsets respected), a dictionary array
    ep_code = eid.indices.take(pc.list_parent_indices(lists)).to_numpy()
    hit = np.zeros((len(eid.dictionary), len(types.dictionary)), bool)
    hit[ep_code, types.indices.to_numpy()] = True  # each (episode, type) pair once, in O(states)
    ep_names, t_names = eid.dictionary.to_pylist(), types.dictionary.to_pylist()
    out: dict[str, set[str]] = {}
    for e, t in zip(*(a.tolist() for a in np.nonzero(hit)), strict=True):
        out.setdefault(ep_names[e], set()).add(t_names[t])
    return out


def load_visibility(replay: str | Path, split: str) -> dict[str, Visibility]:
    """episode_id → Visibility for every episode the scenes table lists."""
    for p in (states_path(replay, split), scenes_path(replay, split)):
        if not p.exists():
            raise ReplayTablesMissing(f"{p} is missing; run `replay --splits {split} --out {replay}` first")
    states = read_parquet(states_path(replay, split), columns=["episode_id", "visible_types"],
                          read_dictionary=["episode_id", "visible_types.list.element"])
    seen = _seen_by_episode(states)
    scenes = read_parquet(scenes_path(replay, split),
                          columns=["episode_id", "object_types", "backend", "status", "reason"]).to_pydict()
    return {
        eid: Visibility(eid, frozenset(seen.get(eid, ())), frozenset(types or ()), backend or "",
                        status or "ok", reason or "")
        for eid, types, backend, status, reason in zip(
            scenes["episode_id"], scenes["object_types"], scenes["backend"], scenes["status"],
            scenes["reason"], strict=True)
    }


def replay_backends(replay: str | Path, split: str) -> list[str]:
    t = read_parquet(scenes_path(replay, split), columns=["backend", "status"]).to_pydict()
    return sorted({b for b, s in zip(t["backend"], t["status"], strict=True) if s == "ok"})


__all__ = ["ReplayTablesMissing", "Visibility", "load_visibility", "replay_backends", "scenes_path",
           "states_path"]
