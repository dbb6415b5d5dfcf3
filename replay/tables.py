"""The ``states`` and ``scenes`` tables: Arrow schemas, a replay's states as columns, JSON Schemas.

``states``: one row per episode state (state k is the state low action k is executed from,
state L the final one). ``scenes``: one row per episode, ok or quarantined, naming the backend.
Rows are sorted (episode_id, state_idx) so a rebuild writes identical bytes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import pyarrow as pa

from .base import EpisodeReplay, StateRow

STATES_SCHEMA = pa.schema(
    [
        ("episode_id", pa.string()),
        ("split", pa.string()),
        ("state_idx", pa.int32()),
        ("high_idx", pa.int32()),
        ("action", pa.string()),
        ("x", pa.float64()),
        ("y", pa.float64()),
        ("z", pa.float64()),
        ("rotation", pa.float64()),
        ("horizon", pa.float64()),
        ("visible_object_ids", pa.list_(pa.string())),
        ("visible_types", pa.list_(pa.string())),
        ("target_u", pa.float64()),  # pixel of low action k's target centre (see StateRow.target_xy)
        ("target_v", pa.float64()),
        ("target_bbox", pa.list_(pa.float64(), 4)),  # [u1, v1, u2, v2] of that target, frame-clipped
        ("near_objects", pa.list_(pa.string())),  # within the widened rule: a superset of visible
    ]
)
SCENES_SCHEMA = pa.schema(
    [
        ("episode_id", pa.string()),
        ("split", pa.string()),
        ("task_path", pa.string()),
        ("scene", pa.string()),
        ("object_types", pa.list_(pa.string())),
        ("backend", pa.string()),
        ("status", pa.string()),  # "ok" | "quarantined"
        ("reason", pa.string()),
        ("n_states", pa.int32()),
        ("input_sha256", pa.string()),  # of the episode + layout the row was replayed from
        ("object_ids", pa.list_(pa.string())),  # every instance placed at the start (known position)
        ("unplaced_types", pa.list_(pa.string())),  # object_types of which an instance may lack one
        ("model_version", pa.string()),  # the backend's model version (geometry: REPLAY_MODEL_VERSION)
    ]
)


_POSE = ("x", "y", "z", "rotation", "horizon")


@dataclass(frozen=True)
class StateColumns:
    """One episode's states as columns, what a worker sends back and :func:`states_table` joins:
    each list column as codes into ``names`` (the object ids) or ``types`` with a count per state,
    a target's pixel and box NaN where its state has none. The geometry backend makes them as
    arrays (:attr:`EpisodeReplay.columns`); a backend that makes rows gets them from its rows."""

    episode_id: str
    split: str
    poses: np.ndarray  # (n, 5): x, y, z, rotation, horizon
    high_idx: np.ndarray  # (n,) int32
    action: list[str]
    names: list[str]
    types: list[str]
    visible: tuple[np.ndarray, np.ndarray]  # (codes into names, per state how many)
    visible_types: tuple[np.ndarray, np.ndarray]  # (codes into types, per state how many)
    near: tuple[np.ndarray, np.ndarray]  # (codes into names, per state how many)
    target: np.ndarray  # (n, 2): pixel u, v of the state's target
    bbox: np.ndarray  # (n, 4): its frame-clipped pixel box

    def __len__(self) -> int:
        return len(self.action)

    @classmethod
    def of_rows(cls, episode_id: str, split: str, rows: Sequence[StateRow]) -> StateColumns:
        names = sorted({i for s in rows for i in (*s.visible_object_ids, *s.near_object_ids)})
        types = sorted({t for s in rows for t in s.visible_types})
        code, tcode = {x: j for j, x in enumerate(names)}, {x: j for j, x in enumerate(types)}

        def coded(lists, codes) -> tuple[np.ndarray, np.ndarray]:
            return (np.array([codes[x] for xs in lists for x in xs], np.int64),
                    np.array([len(xs) for xs in lists], np.int64))

        nan4 = (math.nan,) * 4
        poses = [(s.x, s.y, s.z, s.rotation, s.horizon) for s in rows]
        return cls(episode_id, split, np.array(poses, np.float64).reshape(-1, 5),
                   np.array([s.high_idx for s in rows], np.int32), [s.action for s in rows], names, types,
                   coded([s.visible_object_ids for s in rows], code),
                   coded([s.visible_types for s in rows], tcode),
                   coded([s.near_object_ids for s in rows], code),
                   np.array([s.target_xy or nan4[:2] for s in rows], np.float64).reshape(-1, 2),
                   np.array([s.target_bbox or nan4 for s in rows], np.float64).reshape(-1, 4))

    def rows(self) -> tuple[StateRow, ...]:
        """The states as :class:`StateRow` s."""
        def lists(coded, values) -> list[tuple[str, ...]]:
            codes, counts = coded
            at = np.concatenate([[0], np.cumsum(counts)]).tolist()
            flat = [values[c] for c in codes.tolist()]
            return [tuple(flat[at[k]:at[k + 1]]) for k in range(len(self))]

        def finite(a: np.ndarray) -> list:
            return [tuple(r) if all(map(math.isfinite, r)) else None for r in a.tolist()]

        seen, types, near = (lists(self.visible, self.names), lists(self.visible_types, self.types),
                             lists(self.near, self.names))
        return tuple(StateRow(k, h, a, *p, seen[k], types[k], t, b, near[k]) for k, (h, a, p, t, b) in
                     enumerate(zip(self.high_idx.tolist(), self.action, self.poses.tolist(),
                                   finite(self.target), finite(self.bbox), strict=True)))

    def to_json(self) -> dict[str, Any]:
        """JSON-ready (a killed thor run's parts hold it; NaN is written as null)."""
        return {f.name: _listed(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> StateColumns:
        arr, f8, i8 = np.array, np.float64, np.int64
        coded = [(arr(d[k][0], i8), arr(d[k][1], i8)) for k in ("visible", "visible_types", "near")]
        return cls(d["episode_id"], d["split"], arr(d["poses"], f8).reshape(-1, 5),
                   arr(d["high_idx"], np.int32), list(d["action"]), list(d["names"]), list(d["types"]),
                   *coded,
                   arr(d["target"], f8).reshape(-1, 2), arr(d["bbox"], f8).reshape(-1, 4))


class StateRows(Sequence):
    """:meth:`StateColumns.rows`, made when first read: a replay's table needs only the columns."""

    def __init__(self, columns: StateColumns) -> None:
        self._columns, self._rows = columns, None

    def __len__(self) -> int:
        return len(self._columns)

    def __getitem__(self, k):
        if self._rows is None:
            self._rows = self._columns.rows()
        return self._rows[k]

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sequence) and tuple(self) == tuple(other)

    __hash__ = None


def _listed(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    return [_listed(x) for x in v] if isinstance(v, tuple) else v


def states_columns(rep: EpisodeReplay) -> StateColumns:
    """One replay's states as :class:`StateColumns` (cheap to pickle back from a worker)."""
    if rep.columns is not None:
        return rep.columns
    return StateColumns.of_rows(rep.episode_id, rep.split, rep.states)


def states_table(parts: list[StateColumns]) -> pa.Table:
    """Concatenate per-episode columns, ordered by episode_id (states are in order)."""
    parts = sorted(parts, key=lambda p: p.episode_id)
    n = np.array([len(p) for p in parts], np.int64)
    per_row = pa.array(np.repeat(np.arange(len(parts)), n))
    poses = np.concatenate([p.poses for p in parts]) if parts else np.zeros((0, 5))
    arrays: dict[str, pa.Array] = {
        "episode_id": pa.array([p.episode_id for p in parts], pa.string()).take(per_row),
        "split": pa.array([p.split for p in parts], pa.string()).take(per_row),
        "state_idx": pa.array(_joined([np.arange(k, dtype=np.int32) for k in n], np.int32)),
        "high_idx": pa.array(_joined([p.high_idx for p in parts], np.int32)),
        "action": pa.array([a for p in parts for a in p.action], pa.string()),
        **{c: pa.array(poses[:, j]) for j, c in enumerate(_POSE)},
    }
    for name, coded, values in (("visible_object_ids", "visible", "names"), ("near_objects", "near", "names"),
                                ("visible_types", "visible_types", "types")):
        # each part's codes moved past the values of the parts before it
        first = np.cumsum([0] + [len(getattr(p, values)) for p in parts])
        moved = [getattr(p, coded)[0] + f for p, f in zip(parts, first.tolist(), strict=False)]
        codes = _joined(moved, np.int64)
        offsets = np.zeros(n.sum() + 1, np.int32)
        np.cumsum(_joined([getattr(p, coded)[1] for p in parts], np.int64), out=offsets[1:])
        flat = pa.array([x for p in parts for x in getattr(p, values)], pa.string()).take(pa.array(codes))
        arrays[name] = pa.ListArray.from_arrays(pa.array(offsets), flat, type=STATES_SCHEMA.field(name).type)
    target = np.concatenate([p.target for p in parts]) if parts else np.zeros((0, 2))
    bbox = np.concatenate([p.bbox for p in parts]) if parts else np.zeros((0, 4))
    none, no_box = np.isnan(target[:, 0]), np.isnan(bbox[:, 0])
    arrays["target_u"] = pa.array(target[:, 0], mask=none)
    arrays["target_v"] = pa.array(target[:, 1], mask=none)
    arrays["target_bbox"] = pa.FixedSizeListArray.from_arrays(
        pa.array(np.where(no_box[:, None], 0.0, bbox).ravel()), 4, mask=pa.array(no_box))
    return pa.table({k: arrays[k] for k in STATES_SCHEMA.names}, schema=STATES_SCHEMA)


def _joined(arrays: list[np.ndarray], dtype) -> np.ndarray:
    return np.concatenate(arrays).astype(dtype, copy=False) if arrays else np.zeros(0, dtype)


def scene_row(
    *,
    episode_id: str,
    split: str,
    task_path: str,
    scene: str,
    object_types: list[str] | tuple,
    backend: str,
    status: str,
    reason: str,
    n_states: int,
    input_sha256: str,
    object_ids: list[str] | tuple = (),
    unplaced_types: list[str] | tuple = (),
    model_version: str = "",
) -> dict[str, Any]:
    return {
        "episode_id": episode_id,
        "split": split,
        "task_path": task_path,
        "scene": scene,
        "object_types": list(object_types),
        "backend": backend,
        "status": status,
        "reason": reason,
        "n_states": n_states,
        "input_sha256": input_sha256,
        "object_ids": list(object_ids),
        "unplaced_types": list(unplaced_types),
        "model_version": model_version,
    }


def scenes_table(rows: list[dict[str, Any]]) -> pa.Table:
    rows = sorted(rows, key=lambda r: (r["episode_id"], r["task_path"]))
    return pa.table({n: [r[n] for r in rows] for n in SCENES_SCHEMA.names}, schema=SCENES_SCHEMA)


def json_schema(name: str) -> dict:
    """The JSON Schema (``schemas/replay_<name>.schema.json``) of one row of table ``name``."""
    from importlib import resources

    import orjson

    return orjson.loads(resources.files("qagen").joinpath(f"schemas/replay_{name}.schema.json").read_bytes())
