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

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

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
    visible: tuple[frozenset[str], ...]  # per state: the ids of the objects in view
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
    plain) and the scenes rows of its episodes."""
    t = t.select(DETAIL_STATE_COLUMNS)
    t = t.take(pc.sort_indices(t, [("episode_id", "ascending"), ("state_idx", "ascending")]))
    sp = path
    cols = t.to_pydict()
    per: dict[str, tuple[list[int], list[frozenset[str]], dict[str, int], dict[str, int]]] = {}
    for eid, k, h, types, vis, near in zip(cols["episode_id"], cols["state_idx"], cols["high_idx"],
                                           cols["visible_types"], cols["visible_object_ids"],
                                           cols["near_objects"], strict=True):
        hs, views, seen, close = per.setdefault(eid, ([], [], {}, {}))
        if k != len(hs):
            raise ValueError(f"{sp}: episode {eid}: state_idx {k} where {len(hs)} was next")
        hs.append(h)
        views.append(frozenset(vis or ()))
        for i in vis or ():
            seen.setdefault(i, k)
            close.setdefault(i, k)
        for i in near or ():
            close.setdefault(i, k)
        for ty in set(types or ()) - {object_type(i) for i in vis or ()}:
            seen.setdefault(ty + UNNAMED, k)
            close.setdefault(ty + UNNAMED, k)
    scenes = scenes.select([c for c in DETAIL_SCENE_COLUMNS if c in scenes.column_names]).to_pydict()
    n = len(scenes["episode_id"])
    out = {}
    # a replay without placed instances (or types without a position): none is sure to be unseen
    for eid, ids, unp in zip(scenes["episode_id"], scenes.get("object_ids", [()] * n),
                             scenes.get("unplaced_types", [()] * n), strict=True):
        hs, views, seen, close = per.get(eid, ([], [], {}, {}))
        out[eid] = EpisodeDetail(tuple(hs), tuple(views), seen, close, frozenset(ids or ()),
                                 frozenset(unp or ()))
    return out


__all__ = ["DETAIL_SCENE_COLUMNS", "DETAIL_STATE_COLUMNS", "NEVER", "EpisodeDetail", "details_of",
           "load_details"]
