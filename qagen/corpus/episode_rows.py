"""The release's second config: ``episodes/<split>/part-NNNNN.parquet``, one row per replay state.

What a model with perfect perception would know of an episode, state by state: the plan step
(``high_idx``) and the low action taken from the state with its target types, the agent's pose,
the types (and objectIds) surely seen there and the types that may be in view but are not surely
seen, and the ALFRED frame that shows the state (:mod:`qagen.sources.frames`). Never the plan's
text, an annotation, or any answer: an object question is answered from ``seen_types`` alone,
and the rows hold no sentence to read a summary or a step's words off.

``seen_types`` is the replay's ``visible_types`` of the state, so the union over an episode's
states is ``Visibility.seen``, the types the corpus answers "yes" about; a type's
``Visibility.state`` is uncertain exactly when it is in some state's ``uncertain_types`` and in no
state's ``seen_types``. ``uncertain_types`` of a state: the types of the objects near the view
there (the replay's ``near_objects``) and the scene's types without a known position, less
what is surely seen there. Rows are in (episode_id, state_idx) order, so a question row's
``evidence_states`` index its episode's rows.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc

from qagen.plumbing.fileio import read_parquet, write_parquet
from qagen.plumbing.schema import EPISODE_ARROW_SCHEMA, EPISODES_DIR
from qagen.plumbing.text import object_type
from qagen.sources.replay_tables import states_path

from .load import UsableEpisode
from .shards import ROW_GROUP_SIZE, ROWS_PER_SHARD, ZSTD_LEVEL, chunked_by, sha256_file, shard_count

EPISODE_DICT_COLUMNS = ["split", "episode_id", "action", "action_targets", "seen_types", "uncertain_types"]
# Replay state columns copied as they are.
_COPIED = ("episode_id", "state_idx", "high_idx", "action", "x", "y", "z", "rotation", "horizon")


def episode_shard_path(split: str, j: int) -> str:
    return f"{EPISODES_DIR}/{split}/part-{j:05d}.parquet"


def _targets(u: UsableEpisode) -> dict[int, list[str]]:
    """low action index → its target types (the episode's interactions; navigation has none)."""
    out = {}
    for a in u.episode.low_actions:
        ids = [i for i in (a.object_id, a.receptacle_object_id) if i]
        if ids:
            out[a.idx] = [object_type(i) for i in ids]
    return out


def episode_table(replay: str | Path, split: str, usable: list[UsableEpisode],
                  frames: dict[str, tuple[str | None, ...]] | None = None) -> pa.Table:
    """The episode rows of a split's usable episodes, in (episode_id, state_idx) order.
    ``frames``: episode_id → the frame of each state (:func:`qagen.sources.frames.split_frames`);
    None: no frame names (a build without ALFRED); an episode whose frames are not one per state
    gets none."""
    want = {u.episode.episode_id: u for u in usable}
    t = read_parquet(states_path(replay, split),
                     columns=[*_COPIED, "visible_types", "visible_object_ids", "near_objects"])
    t = t.filter(pc.is_in(t.column("episode_id"), value_set=pa.array(sorted(want), pa.string())))
    t = t.take(pc.sort_indices(t, [("episode_id", "ascending"), ("state_idx", "ascending")]))
    # only what the loop reads becomes Python objects; the copied columns stay Arrow
    cols: dict[str, Any] = {c: t.column(c).to_pylist()
                            for c in ("episode_id", "state_idx", "visible_types", "near_objects")
                            if c in t.column_names}
    with_near = "near_objects" in cols
    n_states = Counter(cols["episode_id"])
    targets: dict[str, dict[int, list[str]]] = {}
    uncertain, frame = [], []
    for eid, k, vis, near in zip(cols["episode_id"], cols["state_idx"], cols["visible_types"],
                                 cols["near_objects"] if with_near else [None] * t.num_rows, strict=True):
        u = want[eid]
        if eid not in targets:
            targets[eid] = _targets(u)
        # A replay without near_objects knows no type of the scene to be surely unseen.
        maybe = {object_type(i) for i in near} | u.visibility.unplaced if with_near else u.visibility.scene
        uncertain.append(sorted(maybe - set(vis)))
        if frames is None:
            frame.append(None)
        else:
            fs = frames.get(eid, ())
            # frames that do not match the states (the source's record and the replayed one
            # disagree) name none of them
            frame.append(fs[k] if len(fs) == n_states[eid] else None)
    rows = {
        "split": pa.array([split] * t.num_rows, pa.string()),
        **{c: t.column(c) for c in _COPIED},
        "action_targets": [targets[e].get(k, []) for e, k in zip(cols["episode_id"], cols["state_idx"],
                                                                 strict=True)],
        "seen_types": t.column("visible_types"),
        "seen_object_ids": t.column("visible_object_ids"),
        "uncertain_types": uncertain,
        "frame": frame,
    }
    return pa.table({f.name: _as(rows[f.name], f.type) for f in EPISODE_ARROW_SCHEMA},
                    schema=EPISODE_ARROW_SCHEMA)


def _as(values: Any, kind: pa.DataType) -> pa.Array | pa.ChunkedArray:
    if isinstance(values, (pa.Array, pa.ChunkedArray)):
        return values if values.type == kind else values.cast(kind)
    return pa.array(values, kind)


def write_episode_shards(out: Path, split: str, table: pa.Table) -> list[dict[str, Any]]:
    """Write a split's episode rows as ``episodes/<split>/part-NNNNN.parquet`` (atomically, old
    parts removed first); return their manifest entries."""
    d = out / EPISODES_DIR / split
    if d.exists():
        for old in d.glob("part-*.parquet"):
            old.unlink()
    entries = []
    for j in range(shard_count(table.num_rows)):
        rel = episode_shard_path(split, j)
        part = table.slice(j * ROWS_PER_SHARD, ROWS_PER_SHARD)
        write_parquet(out / rel, chunked_by(part, ROW_GROUP_SIZE), use_dictionary=EPISODE_DICT_COLUMNS,
                      row_group_size=ROW_GROUP_SIZE, compression_level=ZSTD_LEVEL)
        entries.append({"path": rel, "split": split, "rows": part.num_rows, "sha256": sha256_file(out / rel)})
    return entries


__all__ = ["episode_shard_path", "episode_table",
           "write_episode_shards"]
