"""The thor dump format, and the ``cache`` backend that replays episodes from it.

A machine with AI2-THOR runs ``ThorBackend(dump_dir=...)``; it writes, per episode, the
compact per-state metadata to ``<dump_dir>/<split>/<episode_id>.json.zst``. A machine
without a simulator then builds the same tables from those files with :class:`CacheBackend`.
Both backends turn the dump into an :class:`~replay.base.EpisodeReplay` through
:func:`replay_from_dump`, so a dump replays to exactly what the simulator run produced.

The format is documented in ``docs/replay-backends.md``. In short: zstd-compressed JSON
(never pickle) holding a header and one entry per state; each state lists the agent pose,
the sorted ids of the visible objects, and only the object rows that changed since the
previous state (state 0 holds them all), plus the ids of objects that disappeared.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import orjson
import zstandard

from qagen.plumbing.fileio import write_bytes
from qagen.sources.episode import Episode

from .base import BackendUnavailable, EpisodeReplay, ReplayError, SceneLayout, StateRow, object_type

DUMP_FORMAT = "qagen-thor-dump"
DUMP_VERSION = 1
DUMP_SUFFIX = ".json.zst"
ZSTD_LEVEL = 10
MAX_DUMP_BYTES = 256 << 20  # decompressed; a real episode is a few MB at most
AGENT_KEYS = ("x", "y", "z", "rotation", "horizon")
# Object metadata kept per state (besides "visible", which has its own list). A key the
# simulator does not report is stored as null.
OBJECT_KEYS = (
    "objectId",
    "objectType",
    "position",
    "rotation",
    "parentReceptacles",
    "receptacleObjectIds",
    "isOpen",
    "isToggled",
    "isPickedUp",
    "isSliced",
    "isDirty",
    "isCooked",
    "isFilledWithLiquid",
    "ObjectTemperature",
)
_SAFE_ID = re.compile(r"^[A-Za-z0-9_.-]+$")


def dump_path(root: str | Path, split: str, episode_id: str) -> Path:
    """Where the dump of one episode lives; ids are checked so a path cannot escape ``root``."""
    for what, v in (("split", split), ("episode_id", episode_id)):
        if not _SAFE_ID.match(v) or v in (".", ".."):
            raise ReplayError(f"{what} {v!r} cannot name a cache file")
    return Path(root) / split / f"{episode_id}{DUMP_SUFFIX}"


# -- building a dump from simulator metadata ------------------------------------------


def _vec(v: Any) -> list[float] | None:
    if isinstance(v, dict):
        return [float(v["x"]), float(v["y"]), float(v["z"])]
    return None


def compact_object(obj: dict[str, Any]) -> dict[str, Any]:
    """The kept fields of one object's metadata, as plain JSON values."""
    row: dict[str, Any] = {}
    for k in OBJECT_KEYS:
        v = obj.get(k)
        row[k] = _vec(v) if k in ("position", "rotation") else v
    return row


def compact_state(metadata: dict[str, Any], action: str, prev: dict[str, dict] | None) -> tuple[dict, dict]:
    """One dump state from an AI2-THOR event's metadata, and the full object map it implies.

    ``prev`` is the object map of the previous state (None for state 0); only rows that
    differ from it are stored.
    """
    agent = metadata["agent"]
    pose = {
        "x": float(agent["position"]["x"]),
        "y": float(agent["position"]["y"]),
        "z": float(agent["position"]["z"]),
        "rotation": float(agent["rotation"]["y"]),
        "horizon": float(agent["cameraHorizon"]),
    }
    objects = {o["objectId"]: compact_object(o) for o in metadata["objects"]}
    visible = sorted(o["objectId"] for o in metadata["objects"] if o.get("visible"))
    prev = prev or {}
    changed = [objects[k] for k in sorted(objects) if prev.get(k) != objects[k]]
    removed = sorted(k for k in prev if k not in objects)
    state = {"action": action, "agent": pose, "visible": visible, "objects": changed, "removed": removed}
    return state, objects


def make_dump(
    episode: Episode, states: list[dict], *, ai2thor_version: str, build: str, error: str | None = None
) -> dict[str, Any]:
    return {
        "format": DUMP_FORMAT,
        "version": DUMP_VERSION,
        "episode_id": episode.episode_id,
        "split": episode.split,
        "scene": episode.scene,
        "n_low_actions": len(episode.low_actions),
        "ai2thor_version": ai2thor_version,
        "build": build,
        "error": error,  # why the simulator could not follow the episode; states stop there
        "states": states,
    }


def write_dump(root: str | Path, dump: dict[str, Any]) -> Path:
    """Write one dump atomically; the same dump always gives the same bytes."""
    path = dump_path(root, dump["split"], dump["episode_id"])
    raw = orjson.dumps(dump, option=orjson.OPT_SORT_KEYS)
    write_bytes(path, zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress(raw))
    return path


def read_dump(path: str | Path) -> dict[str, Any]:
    """Load one dump (zstd + JSON only; nothing in it is executed)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ReplayError(f"{path}: not in the cache (no dump for this episode)") from None
    try:
        raw = zstandard.ZstdDecompressor().decompress(data, max_output_size=MAX_DUMP_BYTES)
        dump = orjson.loads(raw)
    except (zstandard.ZstdError, orjson.JSONDecodeError) as e:
        raise ReplayError(f"{path}: <file>: not a zstd-compressed JSON dump ({e})") from None
    if not isinstance(dump, dict):
        raise ReplayError(f"{path}: <file>: top level is not an object")
    return dump


# -- dump → EpisodeReplay ---------------------------------------------------------------


def _bad(path: Any, field: str, msg: str) -> ReplayError:
    return ReplayError(f"{path}: {field}: {msg}")


def _check_header(dump: dict, episode: Episode, path: Any) -> list:
    if dump.get("format") != DUMP_FORMAT:
        raise _bad(path, "format", f"is {dump.get('format')!r}, expected {DUMP_FORMAT!r}")
    if dump.get("version") != DUMP_VERSION:
        raise _bad(path, "version", f"is {dump.get('version')!r}, this reader knows {DUMP_VERSION}")
    for key, want in (("episode_id", episode.episode_id), ("split", episode.split), ("scene", episode.scene)):
        if dump.get(key) != want:
            raise _bad(path, key, f"is {dump.get(key)!r}, the episode's is {want!r}")
    if dump.get("error") is not None:
        # The simulator run quarantined this episode; keep its reason word for word.
        raise ReplayError(str(dump["error"]))
    states = dump.get("states")
    if not isinstance(states, list):
        raise _bad(path, "states", "missing or not a list")
    want = len(episode.low_actions) + 1
    if len(states) != want:
        msg = f"has {len(states)} states, the episode has {want - 1} low actions (needs {want})"
        raise _bad(path, "states", msg)
    return states


def _pose(state: Any, path: Any, where: str) -> tuple[float, ...]:
    agent = state.get("agent") if isinstance(state, dict) else None
    if not isinstance(agent, dict):
        raise _bad(path, f"{where}.agent", "missing or not an object")
    out = []
    for k in AGENT_KEYS:
        v = agent.get(k)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise _bad(path, f"{where}.agent.{k}", f"expected a finite number, got {v!r}")
        out.append(float(v))
    return tuple(out)


def _apply(objects: dict[str, dict], state: dict, path: Any, where: str) -> None:
    for key in ("objects", "removed", "visible"):
        if not isinstance(state.get(key), list):
            raise _bad(path, f"{where}.{key}", "missing or not a list")
    for oid in state["removed"]:
        if objects.pop(oid, None) is None:
            raise _bad(path, f"{where}.removed", f"{oid!r} was not an object of the previous state")
    for i, row in enumerate(state["objects"]):
        if not isinstance(row, dict) or not isinstance(row.get("objectId"), str):
            raise _bad(path, f"{where}.objects[{i}].objectId", "missing or not a string")
        if not isinstance(row.get("objectType"), str):
            raise _bad(path, f"{where}.objects[{i}].objectType", "missing or not a string")
        objects[row["objectId"]] = row


def replay_from_dump(
    dump: dict[str, Any], episode: Episode, backend: str, path: Any = "<dump>"
) -> EpisodeReplay:
    """Check a dump against its episode and turn it into the backend contract's rows."""
    states = _check_header(dump, episode, path)
    objects: dict[str, dict] = {}
    rows = []
    scene_types: tuple[str, ...] = ()
    n = len(episode.low_actions)
    for k, state in enumerate(states):
        where = f"states[{k}]"
        pose = _pose(state, path, where)
        want = episode.low_actions[k].action if k < n else "End"
        if state.get("action") != want:
            raise _bad(path, f"{where}.action", f"is {state.get('action')!r}, the episode's is {want!r}")
        _apply(objects, state, path, where)
        if k == 0:
            scene_types = tuple(sorted({o["objectType"] for o in objects.values()}))
        visible = state["visible"]
        for oid in visible:
            if oid not in objects:
                raise _bad(path, f"{where}.visible", f"{oid!r} is not an object of this state")
        if list(visible) != sorted(set(visible)):
            raise _bad(path, f"{where}.visible", "not sorted and unique")
        high_idx = episode.low_actions[min(k, n - 1)].high_idx
        rows.append(
            StateRow(
                state_idx=k,
                high_idx=high_idx,
                action=want,
                x=pose[0],
                y=pose[1],
                z=pose[2],
                rotation=pose[3],
                horizon=pose[4],
                visible_object_ids=tuple(visible),
                visible_types=tuple(sorted({object_type(o) for o in visible})),
            )
        )
    return EpisodeReplay(
        episode_id=episode.episode_id,
        split=episode.split,
        scene=episode.scene,
        object_types=scene_types,
        backend=backend,
        states=tuple(rows),
    )


class CacheBackend:
    """Replays episodes from metadata that ``ThorBackend(dump_dir=...)`` wrote elsewhere."""

    name = "cache"

    def __init__(self, cache_dir: str | Path):
        ok, why = self.available(cache_dir)
        if not ok:
            raise BackendUnavailable(f"cache backend: {why}")
        self.cache_dir = Path(cache_dir)

    @classmethod
    def available(cls, cache_dir: str | Path | None = None, **_: Any) -> tuple[bool, str]:
        if cache_dir is None:
            return False, "no cache_dir given (the folder of <split>/<episode_id>.json.zst thor dumps)"
        if not Path(cache_dir).is_dir():
            return False, f"cache_dir {cache_dir} does not exist or is not a folder"
        return True, f"thor dumps in {cache_dir}"

    def replay(self, episode: Episode, layout: SceneLayout | None = None) -> EpisodeReplay:
        path = dump_path(self.cache_dir, episode.split, episode.episode_id)
        return replay_from_dump(read_dump(path), episode, self.name, path)

    def close(self) -> None:
        pass
