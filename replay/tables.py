"""The ``states`` and ``scenes`` tables: Arrow schemas, rows from replays, and their JSON Schemas.

``states``: one row per episode state (state k is the state low action k is executed from,
state L the final one). ``scenes``: one row per episode, ok or quarantined, naming the backend.
Rows are sorted (episode_id, state_idx) so a rebuild writes identical bytes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa

from .base import EpisodeReplay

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
    ]
)
# The JSON Schemas ship inside the qagen package (``schemas/`` at the repo root links there).
SCHEMA_DIR = Path(__file__).resolve().parent.parent / "qagen" / "schemas"


def states_columns(rep: EpisodeReplay) -> dict[str, list]:
    """Column lists of one replay's states (cheap to pickle back from a worker)."""
    st = rep.states
    return {
        "episode_id": [rep.episode_id] * len(st),
        "split": [rep.split] * len(st),
        "state_idx": [s.state_idx for s in st],
        "high_idx": [s.high_idx for s in st],
        "action": [s.action for s in st],
        "x": [s.x for s in st],
        "y": [s.y for s in st],
        "z": [s.z for s in st],
        "rotation": [s.rotation for s in st],
        "horizon": [s.horizon for s in st],
        "visible_object_ids": [list(s.visible_object_ids) for s in st],
        "visible_types": [list(s.visible_types) for s in st],
        "target_u": [s.target_xy[0] if s.target_xy else None for s in st],
        "target_v": [s.target_xy[1] if s.target_xy else None for s in st],
    }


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
    }


def states_table(parts: list[dict[str, list]]) -> pa.Table:
    """Concatenate per-episode column dicts, ordered by episode_id (states are already in order)."""
    parts = sorted(parts, key=lambda p: p["episode_id"][0] if p["episode_id"] else "")
    cols = {n: [v for p in parts for v in p[n]] for n in STATES_SCHEMA.names}
    return pa.table(cols, schema=STATES_SCHEMA)


def scenes_table(rows: list[dict[str, Any]]) -> pa.Table:
    rows = sorted(rows, key=lambda r: (r["episode_id"], r["task_path"]))
    return pa.table({n: [r[n] for r in rows] for n in SCENES_SCHEMA.names}, schema=SCENES_SCHEMA)


def json_schema(name: str) -> dict:
    """The JSON Schema (``schemas/replay_<name>.schema.json``) of one row of table ``name``."""
    from importlib import resources

    import orjson

    return orjson.loads(resources.files("qagen").joinpath(f"schemas/replay_{name}.schema.json").read_bytes())
