"""What the robot saw: per-episode object visibility from the replay tables.

Reads ``<replay>/states/<split>.parquet`` (one row a state, ``visible_types`` per state) and
``<replay>/scenes/<split>.parquet`` (the scene inventory and replay status per episode).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from .fileio import read_parquet


class ReplayTablesMissing(FileNotFoundError):
    """The replay folder lacks a table this stage needs."""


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


def states_path(replay: str | Path, split: str) -> Path:
    return Path(replay) / "states" / f"{split}.parquet"


def scenes_path(replay: str | Path, split: str) -> Path:
    return Path(replay) / "scenes" / f"{split}.parquet"


def _codes(a: pa.Array) -> np.ndarray:
    """A null-free integer array as numpy, from its buffer (``np.asarray`` on an Arrow array
    imports pandas, a fifth of a second in every build worker)."""
    width = a.type.bit_width // 8
    return np.frombuffer(a.buffers()[1], dtype=f"<i{width}", count=len(a), offset=a.offset * width)


def _seen_by_episode(table: pa.Table) -> dict[str, set[str]]:
    """episode_id → the types visible in any of its states, for a table whose ``episode_id``
    and ``visible_types`` elements are dictionary-encoded (as :func:`_read_states` reads them):
    the (episode, type) pairs are de-duplicated as integer codes, never as strings (a full
    train split has ~10^6 states)."""
    table = table.unify_dictionaries().combine_chunks()
    eids, lists = table.column("episode_id").chunks, table.column("visible_types").chunks
    if not eids:
        return {}
    eid, lists = eids[0], lists[0]
    types = lists.flatten()  # the list elements (offsets respected), a dictionary array
    ep_code = _codes(eid.indices.take(pc.list_parent_indices(lists)))
    t_code = _codes(types.indices)
    hit = np.zeros((len(eid.dictionary), len(types.dictionary)), bool)
    hit[ep_code, t_code] = True  # each (episode, type) pair once, in O(states)
    ep_names, t_names = eid.dictionary.to_pylist(), types.dictionary.to_pylist()
    out: dict[str, set[str]] = {}
    for e, t in zip(*(a.tolist() for a in np.nonzero(hit)), strict=True):
        out.setdefault(ep_names[e], set()).add(t_names[t])
    return out


def read_states(replay: str | Path, split: str) -> pa.Table:
    """The states table's ``episode_id`` and ``visible_types``, dictionary-encoded (what
    :func:`load_visibility` and :func:`visible_types` read)."""
    p = states_path(replay, split)
    if not p.exists():
        raise ReplayTablesMissing(f"{p} is missing; run `replay --splits {split} --out {replay}` first")
    return read_parquet(p, columns=["episode_id", "visible_types"],
                        read_dictionary=["episode_id", "visible_types.list.element"])


def load_visibility(replay: str | Path, split: str, episode_ids: Iterable[str] | None = None,
                    states: pa.Table | None = None) -> dict[str, Visibility]:
    """episode_id → Visibility for every episode the scenes table lists (only those of
    ``episode_ids`` when given: a build worker groups just its own episodes' states).
    ``states``: the split's :func:`read_states`, when the caller has it already."""
    sp = scenes_path(replay, split)
    if states is None:
        states = read_states(replay, split)
    if not sp.exists():
        raise ReplayTablesMissing(f"{sp} is missing; run `replay --splits {split} --out {replay}` first")
    cols = ["episode_id", "object_types", "backend", "status", "reason"]
    scenes_t = read_parquet(sp, columns=cols)
    if episode_ids is not None:
        keep = pa.array(sorted(set(episode_ids)), pa.string())
        scenes_t = scenes_t.filter(pc.is_in(scenes_t.column("episode_id"), keep))
        states = states.unify_dictionaries().combine_chunks()
        ids = states.column("episode_id").chunks
        if ids:  # test the distinct ids, not every state's
            states = states.filter(pc.is_in(ids[0].dictionary, keep).take(ids[0].indices))
    scenes = scenes_t.to_pydict()
    seen = _seen_by_episode(states)
    out: dict[str, Visibility] = {}
    for eid, types, backend, status, reason in zip(
        scenes["episode_id"], scenes["object_types"], scenes["backend"], scenes["status"], scenes["reason"],
        strict=True,
    ):
        out[eid] = Visibility(eid, frozenset(seen.get(eid, ())), frozenset(types or ()), backend or "",
                              status or "ok", reason or "")
    return out


def visible_types(states: pa.Table) -> tuple[str, ...]:
    """Every type visible in any state of a :func:`read_states` table (sorted): the values of
    its ``visible_types`` dictionary."""
    out: set[str] = set()
    for chunk in states.column("visible_types").chunks:
        out.update(chunk.values.dictionary.to_pylist())
    return tuple(sorted(out))


def replay_backends(replay: str | Path, split: str) -> list[str]:
    t = read_parquet(scenes_path(replay, split), columns=["backend", "status"]).to_pydict()
    return sorted({b for b, s in zip(t["backend"], t["status"], strict=True) if s == "ok"})


__all__ = ["ReplayTablesMissing", "Visibility", "load_visibility", "replay_backends", "scenes_path",
           "read_states", "states_path", "visible_types"]
