"""The replay's stage function, run in the workers: one episode (or a chunk of them) through the
worker's backend into state columns, or a quarantine reason. One backend per worker process, made
at its first episode and reused for the rest (a thor backend holds a Unity player;
replay.thor_player closes it on every way out of the process)."""

from __future__ import annotations

from typing import Any

import orjson
import pyarrow as pa

from qagen.plumbing.fileio import write_bytes
from qagen.sources.episode import Episode

from . import backends
from .base import BackendUnavailable, ReplayError, SceneLayout
from .tables import states_columns, states_table

_WORKER: dict[str, Any] = {}


def init_worker(
    name: str, cache_dir: str | None, opts: dict[str, Any], layouts: dict[str, SceneLayout]
) -> None:
    # The layouts travel once per worker, not once per episode.
    _WORKER["layouts"] = layouts
    _WORKER["want"] = (name, cache_dir, opts)


def _backend() -> Any:
    """The worker's backend for the asked-for configuration; made lazily, so a failure to start it
    reaches the caller as itself (BackendUnavailable), not as a broken pool."""
    name, cache_dir, opts = _WORKER["want"]
    key = (name, cache_dir, orjson.dumps(opts, option=orjson.OPT_SORT_KEYS))
    if _WORKER.get("key") != key:
        close_worker_backend()
        _WORKER["backend"] = backends.get_backend(name, cache_dir, **opts)
        _WORKER["key"] = key
    return _WORKER["backend"]


def close_worker_backend() -> None:
    if "backend" in _WORKER:
        _WORKER.pop("key", None)
        backends.close(_WORKER.pop("backend"))


def replay_item(item: tuple) -> tuple[str, Any]:
    """One episode (JSON, scene[, part]) → ("ok", (object_types, state columns)) or ("quarantined", reason).

    With a part ``(path, header)`` the result is also written there at once (atomically), so a
    killed run loses at most the episodes in flight.
    """
    episode_json, scene = item[0], item[1]
    result = _replay_one(episode_json, scene)
    if len(item) > 2 and item[2] is not None:
        path, header = item[2]
        status, payload = result
        if status == "ok":  # the columns as JSON
            payload = (payload[0], payload[1].to_json(), payload[2])
        write_bytes(path, orjson.dumps({**header, "result": (status, payload)}))
    return result


def replay_chunk(items: list[tuple]) -> tuple[list[tuple[str, Any]], pa.Table]:
    """Some episodes (``replay_item``'s items) → their results, with an ok one's state columns
    replaced by its number of states, and all their states as one table: a few buffers to send
    back and join, not every state's values as Python objects."""
    results, parts = [], []
    for item in items:
        status, payload = replay_item(item)
        if status == "ok":
            types, cols, extra = payload
            parts.append(cols)
            payload = (types, len(cols), extra)
        results.append((status, payload))
    return results, states_table(parts)


def _replay_one(episode_json: bytes, scene: str) -> tuple[str, Any]:
    backend = _backend()
    layout = _WORKER["layouts"][scene]
    try:
        ep = Episode.from_json(episode_json)
        rep = backend.replay(ep, layout)
    except BackendUnavailable:
        raise
    except ReplayError as e:
        return "quarantined", f"replay: {e}"
    except Exception as e:  # one bad episode must not end the run; its reason says what broke
        return "quarantined", f"replay: {type(e).__name__}: {e}"
    if len(rep.states) != len(ep.low_actions) + 1:
        return "quarantined", f"replay: {len(rep.states)} states for {len(ep.low_actions)} low actions"
    extra = {
        "object_ids": list(rep.object_ids),
        "unplaced_types": list(rep.unplaced_types),
        "model_version": rep.model_version,
    }
    return "ok", (list(rep.object_types), states_columns(rep), extra)
