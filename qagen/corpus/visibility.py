"""What the robot saw: per-episode object visibility from the replay tables.

Reads ``<replay>/states/<split>.parquet`` (one row a state, ``visible_types`` per state) and
``<replay>/scenes/<split>.parquet`` (the scene inventory and replay status per episode).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from qagen.plumbing.fileio import read_parquet
from qagen.plumbing.rooms import room_type
from qagen.plumbing.text import object_type
from qagen.sources.replay_tables import ReplayTablesMissing, scenes_path, states_path


@dataclass(frozen=True)
class Visibility:
    episode_id: str
    seen: frozenset[str]  # AI2-THOR types visible in at least one state
    scene: frozenset[str]  # every type in the scene's inventory
    backend: str = ""
    status: str = "ok"  # "ok" | "quarantined"
    reason: str = ""
    # Types with an instance near the frustum (the visibility rule widened by +0.3 m and +10°)
    # at some state; None where the replay did not record it (then no in-scene type is ever
    # sure to be unseen). A superset of ``seen``.
    near: frozenset[str] | None = None
    unplaced: frozenset[str] = frozenset()  # scene types without a known position
    scene_name: str = ""  # "FloorPlan202"
    room_type: int | None = None  # the episode's room type where its source names it (Episode.room)

    @property
    def known_types(self) -> tuple[str, ...]:
        return tuple(sorted(self.seen | self.scene))

    @property
    def room(self) -> int:
        """The episode's room type: its source's, else the one its FloorPlanN scene tells
        (``qagen.plumbing.rooms.room_type``)."""
        return room_type(self.scene_name) if self.room_type is None else self.room_type

    @property
    def maybe_seen(self) -> frozenset[str]:
        """Types the robot may have seen: seen, near, or without a known position. Every other
        type of the scene is surely unseen."""
        if self.near is None:
            return self.seen | self.scene
        return self.seen | self.near | self.unplaced

    def state(self, t: str) -> str:
        """The episode's state of type ``t``: ``SURELY_SEEN``, ``SURELY_UNSEEN`` or ``UNCERTAIN``.

        The replay decides both sure states (``replay.geometry``): a type is surely seen when an
        instance passed the visibility rule at some state while not inferred inside a closed
        container; surely unseen when it is absent from the scene, or every instance has a known
        position and none came within the widened rule at any state, where only a closed container
        of a trusted type (``replay.containment``) may hide what it holds. Anything else (near but
        not surely seen, or without a known position) is uncertain: never asked, neither as a
        "yes", nor as a "no", nor as an either/or option."""
        if t in self.seen:
            return SURELY_SEEN
        return UNCERTAIN if t in self.maybe_seen else SURELY_UNSEEN

    def state_counts(self, universe) -> dict[str, int]:
        """How many types of ``universe`` ∪ the scene fall in each state."""
        every = self.scene | self.seen | frozenset(universe)
        uncertain = len((self.maybe_seen - self.seen) & every)  # state() by sets: a build counts ~350,000
        return {SURELY_SEEN: len(self.seen), UNCERTAIN: uncertain,
                SURELY_UNSEEN: len(every) - len(self.seen) - uncertain}


SURELY_SEEN, UNCERTAIN, SURELY_UNSEEN = "surely seen", "uncertain", "surely unseen"
STATES = (SURELY_SEEN, UNCERTAIN, SURELY_UNSEEN)


def _seen_by_episode(states: pa.Table, column: str = "visible_types") -> dict[str, set[str]]:
    """episode_id → the types visible in any of its states. ``episode_id`` and the
    ``visible_types`` elements are dictionary-encoded, so the (episode, type) pairs are
    de-duplicated as integer codes, never as strings (a full train split has ~10^6 states)."""
    states = states.unify_dictionaries().combine_chunks()
    if not states.num_rows:
        return {}
    eid, lists = _encoded(states.column("episode_id").chunk(0)), states.column(column).chunk(0)
    types = _encoded(lists.flatten())  # the list elements (offsets respected), a dictionary array
    ep_code = eid.indices.take(pc.list_parent_indices(lists)).to_numpy()
    hit = np.zeros((len(eid.dictionary), len(types.dictionary)), bool)
    hit[ep_code, types.indices.to_numpy()] = True  # each (episode, type) pair once, in O(states)
    ep_names, t_names = eid.dictionary.to_pylist(), types.dictionary.to_pylist()
    out: dict[str, set[str]] = {}
    for e, t in zip(*(a.tolist() for a in np.nonzero(hit)), strict=True):
        out.setdefault(ep_names[e], set()).add(t_names[t])
    return out


def _encoded(a: pa.Array) -> pa.DictionaryArray:
    """``a`` dictionary-encoded (as the split-wide reads have it already)."""
    return a if pa.types.is_dictionary(a.type) else pc.dictionary_encode(a)


def load_visibility(replay: str | Path, split: str) -> dict[str, Visibility]:
    """episode_id → Visibility for every episode the scenes table lists."""
    for p in (states_path(replay, split), scenes_path(replay, split)):
        if not p.exists():
            raise ReplayTablesMissing(f"{p} is missing; run `replay --splits {split} --out {replay}` first")
    states = read_parquet(states_path(replay, split), columns=["episode_id", "visible_types", "near_objects"],
                          read_dictionary=["episode_id", "visible_types.list.element",
                                           "near_objects.list.element"])
    return visibility_of(states, read_parquet(scenes_path(replay, split), columns=SCENE_COLUMNS))


SCENE_COLUMNS = ["episode_id", "scene", "object_types", "backend", "status", "reason", "unplaced_types"]


def visibility_of(states: pa.Table, scenes: pa.Table) -> dict[str, Visibility]:
    """:func:`load_visibility` of (part of) a states table (its ``episode_id``, ``visible_types``
    and, where recorded, ``near_objects``; plain or dictionary-encoded) and the scenes rows of its
    episodes."""
    states = states.select([c for c in ("episode_id", "visible_types", "near_objects")
                            if c in states.column_names])
    seen = _seen_by_episode(states)
    # A replay from before near_objects: no in-scene type is sure to be unseen.
    near = _near_by_episode(states) if "near_objects" in states.column_names else None
    scenes = scenes.select([c for c in SCENE_COLUMNS if c in scenes.column_names]).to_pydict()
    unplaced = scenes.get("unplaced_types") or [()] * len(scenes["episode_id"])
    return {
        eid: Visibility(eid, frozenset(seen.get(eid, ())), frozenset(types or ()), backend or "",
                        status or "ok", reason or "",
                        None if near is None else frozenset(near.get(eid, ())) | seen.get(eid, set()),
                        frozenset(unp or ()), scene or "")
        for eid, scene, types, backend, status, reason, unp in zip(
            scenes["episode_id"], scenes["scene"], scenes["object_types"], scenes["backend"],
            scenes["status"], scenes["reason"], unplaced, strict=True)
    }


def _near_by_episode(states: pa.Table) -> dict[str, set[str]]:
    """episode_id → the types of the objects in ``near_objects`` at any state (ids mapped to
    their type once per distinct id, pairs de-duplicated as integer codes)."""
    states = states.unify_dictionaries().combine_chunks()
    if not states.num_rows:
        return {}
    eid, lists = _encoded(states.column("episode_id").chunk(0)), states.column("near_objects").chunk(0)
    ids = _encoded(lists.flatten())
    types = [object_type(i) for i in ids.dictionary.to_pylist()]
    t_names = sorted(set(types))
    code = {t: k for k, t in enumerate(t_names)}
    id_type = np.array([code[t] for t in types] or [0], np.int64)
    ep_code = eid.indices.take(pc.list_parent_indices(lists)).to_numpy()
    hit = np.zeros((len(eid.dictionary), max(1, len(t_names))), bool)
    hit[ep_code, id_type[ids.indices.to_numpy()]] = True
    ep_names = eid.dictionary.to_pylist()
    out: dict[str, set[str]] = {}
    for e, t in zip(*(a.tolist() for a in np.nonzero(hit)), strict=True):
        out.setdefault(ep_names[e], set()).add(t_names[t])
    return out


class EpisodeStates(NamedTuple):
    """One episode's states as the replay recorded them, for the evidence of its answers: per
    state (``state_idx`` k at position k) the plan step it belongs to, and per type the states
    where it is surely seen (its ``visible_types``, whose union is ``Visibility.seen``)."""

    high_idx: tuple[int, ...]
    seen_at: dict[str, tuple[int, ...]]

    def step_states(self, high_idx: int) -> tuple[int, ...]:
        """The states of plan step ``high_idx``: those low actions of the step are executed from,
        and the final state for the last step (the replay tables' indexing)."""
        return _states_by_step(self.high_idx).get(high_idx, ())

    @property
    def every_state(self) -> tuple[int, ...]:
        return tuple(range(len(self.high_idx)))


@lru_cache(maxsize=1 << 12)  # an episode's rows ask it of the same plan steps over and over
def _states_by_step(high_idx: tuple[int, ...]) -> dict[int, tuple[int, ...]]:
    out: dict[int, list[int]] = {}
    for k, h in enumerate(high_idx):
        out.setdefault(h, []).append(k)
    return {h: tuple(ks) for h, ks in out.items()}


def load_episode_states(replay: str | Path, split: str) -> dict[str, EpisodeStates]:
    """episode_id → :class:`EpisodeStates` for every episode the states table holds. Raises
    ValueError naming the table when an episode's ``state_idx`` are not 0, 1, ..., n-1."""
    path = states_path(replay, split)
    if not path.exists():
        raise ReplayTablesMissing(f"{path} is missing; run `replay --splits {split} --out {replay}` first")
    return episode_states_of(read_parquet(path, columns=STATE_COLUMNS), path)


STATE_COLUMNS = ["episode_id", "state_idx", "high_idx", "visible_types"]


def episode_states_of(t: pa.Table, path: str | Path) -> dict[str, EpisodeStates]:
    """:func:`load_episode_states` of (part of) the states table at ``path`` (plain columns)."""
    t = t.select(STATE_COLUMNS)
    if not t.num_rows:
        return {}
    order = pc.sort_indices(t, [("episode_id", "ascending"), ("state_idx", "ascending")])
    if not np.array_equal(order.to_numpy(), np.arange(t.num_rows)):  # a replay writes them in order
        t = t.take(order)
    eid = pc.dictionary_encode(t.column("episode_id")).combine_chunks()  # sorted: equal ids adjacent
    codes = eid.indices.to_numpy()
    starts = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]])
    sizes = np.diff(np.r_[starts, len(codes)])
    first = np.repeat(starts, sizes)  # each state's episode's first row
    bad = np.flatnonzero(t.column("state_idx").to_numpy() != np.arange(len(codes)) - first)
    names = [eid.dictionary[c].as_py() for c in codes[starts].tolist()]
    if len(bad):
        e = int(np.searchsorted(starts, bad[0], side="right")) - 1
        raise ValueError(f"{path}: episode {names[e]}: state_idx is not 0..{sizes[e] - 1}")
    # Each type's states of each episode: the visible types' (episode, type) groups, the types in
    # name order, the states in order within a group (one stable sort, no loop over the ~10^6 pairs).
    lists = t.column("visible_types").combine_chunks()
    rows = pc.list_parent_indices(lists).to_numpy()
    types = pc.dictionary_encode(lists.flatten())
    t_names = types.dictionary.to_pylist()
    rank = np.empty(len(t_names), np.int64)
    rank[sorted(range(len(t_names)), key=t_names.__getitem__)] = np.arange(len(t_names))
    ep = np.repeat(np.arange(len(starts)), sizes)[rows]
    key = ep * max(1, len(t_names)) + rank[types.indices.to_numpy()]
    order = np.argsort(key, kind="stable")
    key, local = key[order], (rows - first[rows])[order].tolist()
    cuts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]]).tolist() + [len(key)]
    by_ep: list[dict[str, tuple[int, ...]]] = [{} for _ in starts]
    group_ep, group_type = np.divmod(key[cuts[:-1]], max(1, len(t_names)))
    by_rank = sorted(t_names)
    for e, r, a, b in zip(group_ep.tolist(), group_type.tolist(), cuts[:-1], cuts[1:], strict=True):
        by_ep[e][by_rank[r]] = tuple(local[a:b])
    hidx = t.column("high_idx").to_pylist()
    return {name: EpisodeStates(tuple(hidx[a:a + n]), seen)
            for name, a, n, seen in zip(names, starts.tolist(), sizes.tolist(), by_ep, strict=True)}


def replay_backends(replay: str | Path, split: str) -> list[str]:
    t = read_parquet(scenes_path(replay, split), columns=["backend", "status"]).to_pydict()
    return sorted({b for b, s in zip(t["backend"], t["status"], strict=True) if s == "ok"})


__all__ = ["SCENE_COLUMNS", "STATES", "STATE_COLUMNS", "SURELY_SEEN", "SURELY_UNSEEN", "UNCERTAIN",
           "EpisodeStates", "ReplayTablesMissing", "Visibility", "episode_states_of", "load_episode_states",
           "load_visibility", "replay_backends", "scenes_path", "states_path", "visibility_of"]
