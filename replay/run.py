"""The replay stage: ingest → replay every episode with one backend → ``states``/``scenes`` tables.

The layout of ``<out>`` (episodes/, states/, scenes/, manifest.json, thor's parts/) is in
replay/README.md.

Episodes are independent, so they are mapped over local processes or Ray by
``qagen.plumbing.executor.map_items``; the stage function is the same under both. A rerun reuses the rows
of every episode whose input hash (episode + layout), backend and replay version are unchanged.
A thor run (hours) also resumes: killed at any point, the same call continues from the episodes
whose parts are written, and ends with the tables an uninterrupted run writes.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
from pathlib import Path
from typing import Any

import orjson
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from qagen.plumbing.executor import default_workers, map_items
from qagen.plumbing.fileio import read_json, write_json, write_parquet
from qagen.sources.base import EpisodeSource
from qagen.sources.ingest import ingest, read_episodes
from qagen.sources.registry import one_source, open_source
from qagen.sources.replay_tables import scenes_path, states_path

from . import backends
from .base import BackendUnavailable, SceneLayout
from .objects import REPLAY_MODEL_VERSION
from .tables import SCENES_SCHEMA, STATES_SCHEMA, StateColumns, scene_row, scenes_table, states_table
from .worker import close_worker_backend, init_worker, replay_chunk

REPLAY_VERSION = "1"
CHUNK = 64  # episodes a worker replays per call, at most (a thor episode takes seconds: one)
_RUN_ONLY = ("replayed", "reused")  # differ between a fresh run and a rerun: kept out of the manifest
VISIBILITY_ENV = "AI2THOR_VISIBILITY_DISTANCE"  # ai2thor 2.1.0 would send it with every action


def _of(r, split: str) -> dict[str, str]:
    """The scenes-table columns an ingested row names."""
    return {"episode_id": r.episode_id, "split": split, "task_path": r.task_path, "scene": r.scene}


def layout_of(src: EpisodeSource, scene: str) -> SceneLayout:
    lay = src.scene_layout(scene)
    openable = {k: tuple(float(x) for x in v) for k, v in sorted(lay.openable.items())}
    return SceneLayout(scene, tuple(lay.object_types), openable)


def _input_hash(episode_json: bytes, layout: SceneLayout) -> str:
    h = hashlib.sha256(episode_json)
    h.update(
        orjson.dumps([layout.scene, list(layout.object_types), layout.openable], option=orjson.OPT_SORT_KEYS)
    )
    return h.hexdigest()


def _chunk_size(n: int, workers: int | None) -> int:
    return max(1, min(CHUNK, -(-n // (4 * (workers or default_workers())))))  # >= 4 chunks a worker


def parts_dir(out: str | Path, split: str) -> Path:
    return Path(out) / "parts" / split


def _resumed(part: Path, header: dict[str, Any]) -> tuple[str, Any] | None:
    """The result a killed run left for this episode, when made from the same input the same way."""
    try:
        d = orjson.loads(part.read_bytes())
    except (OSError, orjson.JSONDecodeError):
        return None
    if not isinstance(d, dict) or any(d.get(k) != v for k, v in header.items()):
        return None
    status, payload = d.get("result") or (None, None)
    if status == "ok":
        types, cols, extra = payload
        try:
            return "ok", (types, StateColumns.from_json(cols), extra)
        except (KeyError, TypeError, ValueError):  # a part of an older layout: replayed again
            return None
    return ("quarantined", payload) if status == "quarantined" else None


# -- the stage --------------------------------------------------------------------------------
def _previous(out: Path, split: str, backend: str) -> tuple[dict[str, dict], pa.Table | None]:
    """Scene rows and states of the last run of this split, when made by the same backend and version."""
    stamp_p, sc_p, st_p = (
        states_path(out, split).with_suffix(".json"),
        scenes_path(out, split),
        states_path(out, split),
    )
    if not (stamp_p.exists() and sc_p.exists() and st_p.exists()):
        return {}, None
    stamp = read_json(stamp_p)
    if (
        stamp.get("replay_version") != REPLAY_VERSION
        or stamp.get("replay_model_version") != REPLAY_MODEL_VERSION
        or stamp.get("backend") != backend
    ):
        return {}, None
    try:
        scenes = pq.read_table(sc_p)
        states = pq.read_table(st_p)
    except (pa.ArrowInvalid, OSError):
        return {}, None
    if scenes.schema != SCENES_SCHEMA or states.schema != STATES_SCHEMA:
        return {}, None
    rows = {r["episode_id"]: r for r in scenes.to_pylist() if r["input_sha256"]}
    return rows, states


def replay_split(
    src: EpisodeSource,
    out: Path,
    split: str,
    backend: str,
    cache_dir: str | None,
    opts: dict[str, Any],
    workers: int | None,
    executor: str,
    progress: bool,
    force: bool,
    resumable: bool = False,
) -> dict[str, Any]:
    """Replays a split's ingested episodes (those not replayed the same way before) and writes its
    states and scenes tables; returns its counts."""
    prev, prev_states = ({}, None) if force else _previous(out, split, backend)
    layouts, scene_rows, todo, todo_meta, reused = _sort_out(src, out, split, backend, prev)
    done: dict[int, tuple[str, Any]] = {}  # results a killed run left in parts/
    runs: list[pa.Table] = []  # states tables, each sorted by episode id
    if resumable:
        done, resumed = _resume(out, split, backend, todo, todo_meta, force)
        runs.append(resumed)
    # in episode-id order, so that the chunks' tables follow one another in the table's order
    left = sorted((i for i in range(len(todo)) if i not in done), key=lambda i: todo_meta[i][0].episode_id)
    got, tables = _replay_items([todo[i] for i in left], split=split, backend=backend, workers=workers,
                                executor=executor, progress=progress,
                                initargs=(backend, cache_dir, opts, layouts))
    runs += tables
    results = {**done, **dict(zip(left, got, strict=True))}
    for (r, sha), (status, payload) in zip(todo_meta, [results[i] for i in range(len(todo))], strict=True):
        if status == "ok":
            types, n_states, extra = payload
            scene_rows.append(scene_row(**_of(r, split), object_types=types, backend=backend, status="ok",
                                        reason="", n_states=n_states, input_sha256=sha, **extra))
        else:
            scene_rows.append(scene_row(**_of(r, split), object_types=[], backend=backend,
                                        status="quarantined", reason=payload, n_states=0, input_sha256=sha))
    if reused and prev_states is not None:
        keep = prev_states.filter(pc.is_in(prev_states["episode_id"], pa.array(reused)))
        # Parquet reads lists back as list<element>; rebuild them as written so the bytes match
        runs.append(pa.Table.from_pylist(keep.to_pylist(), schema=STATES_SCHEMA))
    table = pa.concat_tables(runs) if runs else states_table([])
    if len(runs) > len(tables):  # runs besides the chunks': merge them
        table = table.sort_by([("episode_id", "ascending"), ("state_idx", "ascending")])
    sc = scenes_table(scene_rows)
    _write_split(out, split, backend, table, sc)
    if resumable:  # the tables hold every result now
        shutil.rmtree(parts_dir(out, split), ignore_errors=True)
    statuses = sc.column("status").to_pylist()
    return {
        "episodes": len(statuses),
        "ok": statuses.count("ok"),
        "quarantined": statuses.count("quarantined"),
        "states": table.num_rows,
        "replayed": len(todo) - len(done),
        "reused": len(reused) + len(done),  # done: results a killed run left in parts/
    }


def _sort_out(src: EpisodeSource, out: Path, split: str, backend: str, prev: dict[str, dict]) -> tuple:
    """The split's ingested episodes, sorted out: each scene's layout; the scene rows known already
    (quarantined at ingest, or replayed before from the same input); the episodes to replay
    (JSON, scene) with their (ingest row, input hash); and the ids of the ok episodes reused."""
    layouts: dict[str, SceneLayout] = {}
    scene_rows: list[dict[str, Any]] = []
    todo: list[tuple] = []
    todo_meta: list[tuple[Any, str]] = []
    reused: list[str] = []
    for r in read_episodes(out, split):
        if r.status != "ok":
            scene_rows.append(scene_row(**_of(r, split), object_types=[], backend=backend,
                                        status="quarantined", reason=f"ingest: {r.reason}", n_states=0,
                                        input_sha256=""))
            continue
        if r.scene not in layouts:
            layouts[r.scene] = layout_of(src, r.scene)
        sha = _input_hash(r.episode, layouts[r.scene])
        old = prev.get(r.episode_id)
        if old is not None and old["input_sha256"] == sha:
            scene_rows.append(old)
            if old["status"] == "ok":
                reused.append(r.episode_id)
            continue
        todo.append((r.episode, r.scene))
        todo_meta.append((r, sha))
    return layouts, scene_rows, todo, todo_meta, reused


def _resume(out: Path, split: str, backend: str, todo: list[tuple], todo_meta: list[tuple[Any, str]],
            force: bool) -> tuple[dict[int, tuple[str, Any]], pa.Table]:
    """The results a killed run left in parts/ (by index in ``todo``) and their states; every other
    item of ``todo`` gets the part to write its result to."""
    parts = parts_dir(out, split)
    if force:
        shutil.rmtree(parts, ignore_errors=True)
    done: dict[int, tuple[str, Any]] = {}
    resumed = []
    for i, (r, sha) in enumerate(todo_meta):
        header = {"replay_version": REPLAY_VERSION, "replay_model_version": REPLAY_MODEL_VERSION,
                  "backend": backend, "input_sha256": sha}
        path = parts / f"{r.episode_id}.json"
        got = None if force else _resumed(path, header)
        if got is None:
            todo[i] = (*todo[i], (path, header))
        elif got[0] == "ok":
            types, cols, extra = got[1]
            resumed.append(cols)
            done[i] = ("ok", (types, len(cols), extra))
        else:
            done[i] = got
    return done, states_table(resumed)


def _replay_items(items: list[tuple], *, split: str, backend: str, workers: int | None, executor: str,
                  progress: bool, initargs: tuple) -> tuple[list[tuple[str, Any]], list[pa.Table]]:
    """``replay_item``'s items replayed in chunks over the workers: their results in order, and
    each chunk's states table."""
    size = 1 if backend == "thor" else _chunk_size(len(items), workers)
    chunks = [items[j : j + size] for j in range(0, len(items), size)]
    mapped = map_items(
        replay_chunk,
        chunks,
        workers=workers,
        executor=executor,
        desc=f"replay {split}",
        progress=progress,
        chunksize=1,
        initializer=init_worker,
        initargs=initargs,
        count=len,
    )
    results, tables = [], []
    for got, table in mapped:
        results += got
        tables.append(table)
    return results, tables


def _write_split(out: Path, split: str, backend: str, states: pa.Table, scenes: pa.Table) -> None:
    # The stamp goes first, back last: a split stopped between its tables is not taken as finished.
    states_path(out, split).with_suffix(".json").unlink(missing_ok=True)
    write_parquet(states_path(out, split), states.combine_chunks())
    write_parquet(scenes_path(out, split), scenes)
    write_json(
        states_path(out, split).with_suffix(".json"),
        {"replay_version": REPLAY_VERSION, "replay_model_version": REPLAY_MODEL_VERSION, "backend": backend},
    )


def run_replay(
    splits: list[str] | tuple[str, ...],
    out: str | Path,
    alfred: str | Path | EpisodeSource | None = None,
    backend: str = "auto",
    cache_dir: str | Path | None = None,
    workers: int | None = None,
    executor: str = "local",
    progress: bool = True,
    force: bool = False,
    backend_opts: dict[str, Any] | None = None,
    source: str | Path | EpisodeSource | None = None,
) -> dict[str, Any]:
    """Replay ``splits`` of the episode source into ``out`` (``source``: as
    ``qagen.sources.registry.open_source`` takes it, None: ALFRED at its default location;
    ``alfred``: the same, by the older name); returns the manifest (written to ``<out>/manifest.json``) plus
    ``this_run``: per split, how many episodes were replayed and how many reused from the last run.

    Raises BackendUnavailable, saying what is missing, when the asked-for backend cannot start.
    """
    out = Path(out)
    src = open_source(one_source(source, alfred))
    opts = dict(backend_opts or {})
    cache = str(cache_dir) if cache_dir is not None else None
    # ai2thor 2.1.0 would put this variable's value into every action; the corpus must not depend
    # on a user's environment, so it is cleared for the run (workers inherit that) and recorded.
    cleared = {VISIBILITY_ENV: os.environ.pop(VISIBILITY_ENV)} if VISIBILITY_ENV in os.environ else {}
    if cleared:
        print(
            f"replay: ignoring ${VISIBILITY_ENV}={cleared[VISIBILITY_ENV]} (ALFRED's 1.5 m)", file=sys.stderr
        )
    try:
        return _run(splits, out, src, backend, cache, workers, executor, progress, force, opts, cleared)
    finally:
        os.environ.update(cleared)


def _run(
    splits, out, src, backend, cache, workers, executor, progress, force, opts, cleared
) -> dict[str, Any]:
    name, why = backends.resolve(backend, cache, **opts)
    settings: dict[str, Any] = {}
    # Fail at once, in the parent, when the backend cannot start (not once per worker).
    if name == "thor":
        ok, msg = backends.thor_available(**opts)
        if not ok:
            raise BackendUnavailable(f"thor backend: {msg}")
        from .thor import DEFAULT_TIMEOUT, ThorBackend
        from .thor_player import default_workers as thor_workers

        workers = workers or thor_workers()
        settings = {
            "thor": {**ThorBackend.settings(opts.get("timeout", DEFAULT_TIMEOUT)), "cleared_env": cleared}
        }
    elif name == "cache":
        backends.close(backends.get_backend("cache", cache))
    ingest(src, splits, out, progress=progress)
    try:
        counts = {
            s: replay_split(
                src, out, s, name, cache, opts, workers, executor, progress, force, resumable=name == "thor"
            )
            for s in splits
        }
    finally:
        # with one worker the backend ran in this process: a simulator must not outlive the run
        close_worker_backend()
    manifest = {
        "replay_version": REPLAY_VERSION,
        "replay_model_version": REPLAY_MODEL_VERSION,
        "backend": {s: name for s in splits},
        "backend_choice": {"asked": backend, "used": name, "why": why},
        **settings,
        "splits": {s: {k: v for k, v in c.items() if k not in _RUN_ONLY} for s, c in counts.items()},
        "inputs": src.checksums(list(splits)),
        "ok": sum(c["ok"] for c in counts.values()),
        "quarantined": sum(c["quarantined"] for c in counts.values()),
    }
    prev = out / "manifest.json"
    if prev.exists():  # keep the entries of splits replayed by an earlier call
        old = read_json(prev)
        same = (old.get("replay_version"), old.get("replay_model_version"))
        if same == (REPLAY_VERSION, REPLAY_MODEL_VERSION):
            for key in ("backend", "splits"):
                manifest[key] = {**old.get(key, {}), **manifest[key]}
            manifest["inputs"] = {**old.get("inputs", {}), **manifest["inputs"]}
            manifest["ok"] = sum(c["ok"] for c in manifest["splits"].values())
            manifest["quarantined"] = sum(c["quarantined"] for c in manifest["splits"].values())
    write_json(prev, manifest)
    return {**manifest, "this_run": {s: {k: c[k] for k in _RUN_ONLY} for s, c in counts.items()}}
