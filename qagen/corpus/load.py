"""A split's episodes, ready for questions: each ingested episode either usable (its
:class:`~qagen.sources.episode.Episode` view, :class:`~qagen.corpus.visibility.Visibility` and
:class:`~qagen.corpus.questions.EpisodeFacts`) or excluded with a reason naming the stage and field."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from msgspec import UNSET
from tqdm.auto import tqdm

from qagen.plumbing.fileio import decoded, read_parquet
from qagen.sources.episode import Episode, EpisodeError
from qagen.sources.ingest import IngestRow, frames_of, ingest_rows, read_episodes_table
from qagen.sources.replay_tables import ReplayTablesMissing, episodes_path, scenes_path, states_path

from .questions import EpisodeFacts, episode_facts
from .visibility import (
    SCENE_COLUMNS,
    STATE_COLUMNS,
    EpisodeStates,
    Visibility,
    episode_states_of,
    visibility_of,
)


class UsableEpisode(NamedTuple):
    episode: Episode
    visibility: Visibility
    facts: EpisodeFacts


@dataclass
class SplitEpisodes:
    split: str
    usable: list[UsableEpisode] = field(default_factory=list)  # sorted by episode id
    excluded: list[dict[str, str]] = field(default_factory=list)  # sorted by task path
    # episode_id → its replay states (the evidence of its answers); {} where not loaded
    states: dict[str, EpisodeStates] = field(default_factory=dict)


def load_rows(split: str, rows: list[IngestRow], vis: dict[str, Visibility],
              progress: bool = False) -> SplitEpisodes:
    """Ingested rows of a split with their visibility, sorted into usable and excluded."""
    out = SplitEpisodes(split)
    for r in tqdm(rows, desc=f"load {split}", unit="ep", disable=not progress):
        def excl(reason: str, r=r) -> None:
            out.excluded.append({"split": split, "episode_id": r.episode_id, "task_path": r.task_path,
                                 "reason": reason})

        if r.status != "ok":
            excl(f"ingest: {r.reason}")
            continue
        v = vis.get(r.episode_id)
        if v is None:
            excl("replay: no row in the scenes table")
            continue
        if v.status != "ok":
            excl(f"replay: {v.reason}")
            continue
        try:
            ep = r.load_qa_view()
            facts = episode_facts(ep, v.known_types)
        except EpisodeError as e:
            excl(f"generate: {e.reason}")
            continue
        except (KeyError, TypeError, ValueError) as e:
            excl(f"generate: unreadable episode record ({type(e).__name__}: {e})")
            continue
        if ep.room_type is not UNSET:  # the source names the room: the scene's number may not
            v = replace(v, room_type=ep.room_type)
        out.usable.append(UsableEpisode(ep, v, facts))
    out.usable.sort(key=lambda u: u.episode.episode_id)
    out.excluded.sort(key=lambda x: (x["task_path"], x["episode_id"]))
    return out


def load_split(replay: str | Path, split: str, progress: bool = False) -> SplitEpisodes:
    """Every ingested episode of a split, usable or excluded (see :func:`load_rows`)."""
    return SplitTables.read(replay, split).load(progress)


# What a split's episodes are loaded from, of the replay's states table.
LOAD_STATE_COLUMNS = [*STATE_COLUMNS, "near_objects"]


@dataclass(frozen=True)
class SplitTables:
    """A split's episodes, scenes and states tables as Arrow, each sorted by episode id (the states
    by (episode_id, state_idx)), and each episode's rows of the states. Arrow is compact beside the
    Python objects an episode is loaded as (train's states: 64 MiB, their strings dictionary-encoded,
    against ~750 MiB for train loaded whole), so a stage reads each table once and loads a chunk of
    episodes at a time (:meth:`chunk`, :meth:`load`), on its workers, which fork with the tables."""

    replay: str
    split: str
    episodes: pa.Table  # the ingest rows, with the qa view (and frames, where read)
    scenes: pa.Table
    states: pa.Table
    state_rows: dict[str, tuple[int, int]]  # episode_id → its first and end row of ``states``

    @classmethod
    def read(cls, replay: str | Path, split: str, *, frames: bool = False,
             state_columns: list[str] = LOAD_STATE_COLUMNS,
             scene_columns: list[str] = SCENE_COLUMNS) -> SplitTables:
        """The tables of ``split`` (``state_columns`` of the states and ``scene_columns`` of the
        scenes, whichever of them it has; ``frames``: the episodes' frames too). Raises
        ReplayTablesMissing naming a missing table."""
        if not episodes_path(replay, split).exists():
            raise ReplayTablesMissing(f"{episodes_path(replay, split)} is missing; run `replay` or pass "
                                      "--alfred")
        for p in (states_path(replay, split), scenes_path(replay, split)):
            if not p.exists():
                raise ReplayTablesMissing(f"{p} is missing; run `replay --splits {split} --out {replay}` "
                                          "first")
        episodes = _sorted(read_episodes_table(replay, split, qa_view=True, frames=frames), ["episode_id"])
        scenes = read_parquet(scenes_path(replay, split), columns=scene_columns)
        # The states' strings dictionary-encoded (train's 206 MiB → 64 MiB); a chunk's are plain.
        states = _sorted(read_parquet(states_path(replay, split), columns=state_columns,
                                      read_dictionary=_DICTIONARY_COLUMNS), ["episode_id", "state_idx"])
        eid = pc.dictionary_encode(states.column("episode_id")).combine_chunks()  # sorted: codes ascend
        starts = np.searchsorted(eid.indices.to_numpy(zero_copy_only=False),
                                 np.arange(len(eid.dictionary) + 1)).tolist()
        names = eid.dictionary.to_pylist()
        rows = {e: (a, b) for e, a, b in zip(names, starts[:-1], starts[1:], strict=True)}
        return cls(str(replay), split, episodes, scenes, states, rows)

    def __len__(self) -> int:
        return self.episodes.num_rows

    def chunk(self, lo: int, hi: int) -> SplitTables:
        """The tables of the episodes of rows ``lo:hi`` of :attr:`episodes` (by id): the episodes a
        slice, the scenes and the states copies of their rows (the states' strings plain, as the
        file has them)."""
        episodes = self.episodes.slice(lo, hi - lo)
        ids = episodes.column("episode_id")
        spans = {e: self.state_rows[e] for e in ids.to_pylist() if e in self.state_rows}
        first = min((a for a, _ in spans.values()), default=0)
        end = max((b for _, b in spans.values()), default=first)
        scenes = self.scenes.filter(pc.is_in(self.scenes.column("episode_id"),
                                             value_set=ids.combine_chunks()))
        return SplitTables(self.replay, self.split, episodes, scenes, _plain(self.states, first, end),
                           {e: (a - first, b - first) for e, (a, b) in spans.items()})

    def load(self, progress: bool = False, *, states: bool = True) -> SplitEpisodes:
        """The episodes of these tables, usable or excluded (:func:`load_rows`), with the replay
        states of the usable ones (``states`` False: without, ``SplitEpisodes.states`` empty)."""
        vis = visibility_of(self.states, self.scenes)
        out = load_rows(self.split, ingest_rows(self.episodes), vis, progress)
        if not states:
            return out
        states = episode_states_of(self.states, states_path(self.replay, self.split))
        out.states = {u.episode.episode_id: states[u.episode.episode_id] for u in out.usable}
        return out

    def frames(self) -> dict[str, tuple[str | None, ...]] | None:
        """episode_id → its states' frames, where read and ingested (``read_frames``)."""
        return frames_of(self.episodes)


_DICTIONARY_COLUMNS = ["action", "visible_types.list.element", "visible_object_ids.list.element",
                       "near_objects.list.element"]


def _plain(t: pa.Table, first: int, end: int) -> pa.Table:
    """Rows ``first:end`` of ``t`` in their own buffers (a slice would carry, and pickle, the whole
    table's), each dictionary-encoded column as plain as the file has it."""
    return decoded(t.take(pa.array(np.arange(first, end))))


def _sorted(t: pa.Table, keys: list[str]) -> pa.Table:
    """``t`` sorted by ``keys`` (stable), untouched when it already is (the replay writes its
    states in order)."""
    order = pc.sort_indices(t, [(k, "ascending") for k in keys])
    return t if np.array_equal(order.to_numpy(), np.arange(t.num_rows)) else t.take(order)


__all__ = ["LOAD_STATE_COLUMNS", "SplitEpisodes", "SplitTables", "UsableEpisode", "load_rows", "load_split"]
