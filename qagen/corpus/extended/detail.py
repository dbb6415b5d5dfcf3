"""What the robot saw state by state, instance by instance: the replay's per-state record that the
extended question types need and the nine do not (those read one set of types per episode,
:class:`~qagen.corpus.visibility.Visibility`).

One :class:`EpisodeDetail` per episode, from ``<replay>/states/<split>.parquet`` (per state its plan
step, the ids of the objects that passed the visibility rule and of those that came near the view)
and ``<replay>/scenes/<split>.parquet`` (the placed instances and the types without a known
position). An instance is surely seen from the first state it is visible in; it is surely unseen
up to a state when it has a known position and came neither into nor near the view before it;
anything else is uncertain and never asked, the rule of ``Visibility.state`` taken per instance
and per moment. A replay that names a visible type without its instance (or lists no placed
instances) still tells when the type was first seen, never how many of it were.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from qagen.plumbing.fileio import read_parquet
from qagen.plumbing.text import object_type
from qagen.sources.replay_tables import ReplayTablesMissing, scenes_path, states_path

NEVER = 1 << 30  # the first state of something that never happened
UNNAMED = "|?"  # the id suffix of an instance of a visible type the replay did not name


@dataclass(frozen=True)
class EpisodeDetail:
    high_idx: tuple[int, ...]  # per state (state_idx k at position k): its plan step
    visible: Sequence[frozenset[str]]  # per state: the ids of the objects in view
    first_seen: dict[str, int]  # instance id -> the first state it is visible in
    first_near: dict[str, int]  # instance id -> the first state it is visible in or near the view
    placed: frozenset[str]  # instance ids with a known position (the scene's object_ids)
    unplaced: frozenset[str]  # types without a known position: their instances are never sure

    def step_start(self, high_idx: int) -> int:
        """The first state of plan step ``high_idx`` (NEVER if the replay has none)."""
        try:
            return self.high_idx.index(high_idx)
        except ValueError:
            return NEVER

    @cached_property
    def _by_type(self) -> dict[str, list[str]]:
        out: dict[str, list[str]] = {}
        for i in sorted(self.placed | self.first_near.keys()):
            out.setdefault(object_type(i), []).append(i)
        return out

    def instances(self, t: str) -> list[str]:
        """Every instance of type ``t`` the replay knows of, sorted."""
        return self._by_type.get(t, [])

    @cached_property
    def _type_firsts(self) -> tuple[dict[str, int], dict[str, int]]:
        """Per type its first state seen and first state near, every type at once: the types'
        questions ask them of every plan step."""
        seen, near = {}, {}
        for t, ids in self._by_type.items():
            seen[t] = min((self.first_seen[i] for i in ids if i in self.first_seen), default=NEVER)
            if t in self.unplaced or any(i not in self.placed and i not in self.first_near for i in ids):
                near[t] = 0
            else:
                near[t] = min((self.first_near[i] for i in ids if i in self.first_near), default=NEVER)
        return seen, near

    def type_first_seen(self, t: str) -> int:
        return self._type_firsts[0].get(t, NEVER)

    @property
    def first_seen_by_type(self) -> dict[str, int]:
        """type → :meth:`type_first_seen`, for the types the replay knows an instance of (NEVER
        for any other)."""
        return self._type_firsts[0]

    def type_first_near(self, t: str) -> int:
        """The first state an instance of ``t`` is near or in the view; 0 where some instance has
        no known position (it may have been in view from the start)."""
        return self._type_firsts[1].get(t, 0 if t in self.unplaced else NEVER)

    def count_seen(self, t: str) -> int | None:
        """How many instances of ``t`` were surely seen, where every instance is sure (seen, or
        placed and never near the view); None where one instance is uncertain."""
        if t in self.unplaced:
            return None
        n = 0
        for i in self.instances(t):
            if i.endswith(UNNAMED):
                return None
            if i in self.first_seen:
                n += 1
            elif i in self.first_near or i not in self.placed:
                return None
        return n


def load_details(replay: str | Path, split: str) -> dict[str, EpisodeDetail]:
    """episode_id -> :class:`EpisodeDetail` for every episode of the split's scenes table."""
    sp, cp = states_path(replay, split), scenes_path(replay, split)
    for p in (sp, cp):
        if not p.exists():
            raise ReplayTablesMissing(f"{p} is missing; run `replay --splits {split} --out {replay}` first")
    return details_of(read_parquet(sp, columns=DETAIL_STATE_COLUMNS), read_parquet(cp), sp)


# What the detail reads of the states table and of the scenes table.
DETAIL_STATE_COLUMNS = ["episode_id", "state_idx", "high_idx", "visible_types", "visible_object_ids",
                        "near_objects"]
DETAIL_SCENE_COLUMNS = ["episode_id", "object_ids", "unplaced_types"]


def details_of(t: pa.Table, scenes: pa.Table, path: str | Path) -> dict[str, EpisodeDetail]:
    """:func:`load_details` of (part of) the states table at ``path`` (``DETAIL_STATE_COLUMNS``,
    plain) and the scenes rows of its episodes. The firsts are taken in Arrow and numpy over every
    (state, object) pair at once: per state in Python, they were more than loading the episodes."""
    t = t.select(DETAIL_STATE_COLUMNS)
    t = t.take(pc.sort_indices(t, [("episode_id", "ascending"), ("state_idx", "ascending")]))
    eid = pc.dictionary_encode(t.column("episode_id")).combine_chunks()  # sorted: codes ascend
    names = eid.dictionary.to_pylist()
    row_e = eid.indices.to_numpy(zero_copy_only=False).astype(np.int64)
    starts = np.searchsorted(row_e, np.arange(len(names) + 1))
    row_k = t.column("state_idx").to_numpy().astype(np.int64)
    next_k = np.arange(t.num_rows) - starts[row_e]
    if (bad := np.flatnonzero(row_k != next_k)).size:
        j = int(bad[0])
        raise ValueError(f"{path}: episode {names[row_e[j]]}: state_idx {row_k[j]} where {next_k[j]} was "
                         "next")
    visible = t.column("visible_object_ids").combine_chunks()
    vis_rows, vis_ids = _pairs(visible)
    near_rows, near_ids = _pairs(t.column("near_objects").combine_chunks())
    type_rows, types = _pairs(t.column("visible_types").combine_chunks())
    # a visible type none of the state's visible ids is of: an instance the replay did not name
    ids, id_codes = _codes(vis_ids)
    of_ids = pa.array([object_type(i) for i in ids], pa.string()).take(pa.array(id_codes))
    codes = _codes(pa.concat_arrays([types, of_ids]))[1]
    n = len(codes) + 1
    own, theirs = codes[: len(type_rows)], codes[len(type_rows):]
    unnamed = ~pc.is_in(pa.array(type_rows * n + own), value_set=pa.array(vis_rows * n + theirs)).to_numpy(
        zero_copy_only=False)
    u_ids = pc.binary_join_element_wise(types.filter(pa.array(unnamed)), UNNAMED, "")
    u_rows = type_rows[unnamed]
    seen = _firsts(row_e, row_k, [(vis_rows, vis_ids), (u_rows, u_ids)], len(names))
    close = _firsts(row_e, row_k, [(vis_rows, vis_ids), (near_rows, near_ids), (u_rows, u_ids)], len(names))
    high = t.column("high_idx").to_numpy().tolist()
    per = {e: (tuple(high[a:b]), _Views(visible.slice(a, b - a)), seen[j], close[j])
           for j, (e, a, b) in enumerate(zip(names, starts[:-1].tolist(), starts[1:].tolist(), strict=True))}
    scenes = scenes.select([c for c in DETAIL_SCENE_COLUMNS if c in scenes.column_names]).to_pydict()
    n = len(scenes["episode_id"])
    out = {}
    # a replay without placed instances (or types without a position): none is sure to be unseen
    for eid, ids, unp in zip(scenes["episode_id"], scenes.get("object_ids", [()] * n),
                             scenes.get("unplaced_types", [()] * n), strict=True):
        hs, views, first, near = per.get(eid, ((), _Views(pa.array([], pa.list_(pa.string()))), {}, {}))
        out[eid] = EpisodeDetail(hs, views, first, near, frozenset(ids or ()), frozenset(unp or ()))
    return out


class _Views(Sequence):
    """Per state of an episode, the ids of the objects in view (``EpisodeDetail.visible``), made
    a frozenset when asked: few states are asked of, and a frozenset for each was most of the time."""

    def __init__(self, lists: pa.ListArray) -> None:
        self._lists = lists

    def __len__(self) -> int:
        return len(self._lists)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        return frozenset(self._lists[k].as_py() or ())


def _pairs(lists: pa.ListArray) -> tuple[np.ndarray, pa.Array]:
    """(row, value) of every value of a list column, as the rows and the values."""
    rows = pc.list_parent_indices(lists).to_numpy(zero_copy_only=False).astype(np.int64)
    return rows, pc.list_flatten(lists).cast(pa.string())


def _codes(values: pa.Array) -> tuple[list[str], np.ndarray]:
    """The distinct values and each value's number among them."""
    enc = pc.dictionary_encode(values)
    return enc.dictionary.to_pylist(), enc.indices.to_numpy(zero_copy_only=False).astype(np.int64)


def _firsts(row_e: np.ndarray, row_k: np.ndarray, parts: list[tuple[np.ndarray, pa.Array]],
            episodes: int) -> list[dict[str, int]]:
    """Per episode, id → the first state it is among ``parts`` ((rows, ids) of (state, id) pairs)."""
    rows = np.concatenate([r for r, _ in parts])
    names, code = _codes(pa.concat_arrays([v for _, v in parts]))
    m = len(names) + 1
    firsts = pa.table({"key": row_e[rows] * m + code, "k": row_k[rows]}).group_by(
        "key", use_threads=False).aggregate([("k", "min")])
    out: list[dict[str, int]] = [{} for _ in range(episodes)]
    for key, k in zip(firsts.column("key").to_pylist(), firsts.column("k_min").to_pylist(), strict=True):
        out[key // m][names[key % m]] = k
    return out


__all__ = ["DETAIL_SCENE_COLUMNS", "DETAIL_STATE_COLUMNS", "NEVER", "EpisodeDetail", "details_of",
           "load_details"]
