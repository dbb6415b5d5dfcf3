"""``qagen build``: episodes + replay tables → ``<out>/<split>/part-NNNNN.parquet`` + ``manifest.json``.

The build is a sequence of library stages, each with one record type at its boundary:
load (:class:`~qagen.corpus.load.SplitEpisodes`) → priors (:class:`~qagen.corpus.priors.Priors`) and
sentence pools (one map on the executor) → generate (:class:`~qagen.corpus.buildgen.SplitRows`, on
the executor) → shards → manifest. Order of writing makes a half-finished build unmistakable:
the old manifest is removed first, shards, ``priors.json`` and ``rules.json`` are written (each
atomically), and the manifest, which is the only thing ``validate`` trusts, comes last. Every
output is a pure function of the inputs and the seed, so a rebuild is byte-identical.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pyarrow as pa
from msgspec import UNSET

from qagen.plumbing.errors import UsageError
from qagen.plumbing.executor import EXECUTORS
from qagen.plumbing.fileio import read_json, write_json
from qagen.plumbing.nogc import without_cyclic_gc
from qagen.plumbing.outdir import staged_output
from qagen.plumbing.releases import RULES_FILE
from qagen.plumbing.schema import OOD_QTYPES, OOD_SPLIT, SCHEMA_VERSION
from qagen.sources.base import EpisodeSource, SourceNotFound
from qagen.sources.ingest import ingest, ingest_stamp
from qagen.sources.registry import open_source
from qagen.sources.replay_tables import (
    ReplayTablesMissing,
    replay_model_version,
    require_tables,
    scenes_path,
    states_path,
)

from .buildcheck import check_build_inputs, one_source
from .buildgen import GenParams, SplitRows, SplitScan, fit_and_pools, generate_rows, scan_splits
from .counts import split_summary
from .episode_rows import EPISODE_STATE_COLUMNS, EpisodeShards
from .generate import GENERATOR_VERSION
from .load import LOAD_STATE_COLUMNS, SplitTables, load_split
from .ood import ood_table
from .priors import Priors
from .qtypes import DEFAULT_MAX_PER_TYPE, TABLE
from .rules import build_rules
from .shards import (
    DICT_COLUMNS,
    ROW_GROUP_SIZE,
    ROWS_PER_SHARD,
    ZSTD_LEVEL,
    sha256_file,
    write_shards,
    write_split,
)
from .visibility import replay_backends

PRIORS_FILE = "priors.json"
# What the build reads of the states: what loading an episode reads, and the episodes config's columns.
TABLE_STATE_COLUMNS = list(dict.fromkeys([*LOAD_STATE_COLUMNS, *EPISODE_STATE_COLUMNS]))


class BuildError(RuntimeError):
    """A build that cannot start or finish (bad arguments, missing inputs, no priors); the
    message says what happened."""


@without_cyclic_gc
def build(
    replay: str | Path,
    out: str | Path,
    *,
    source: str | Path | EpisodeSource | bool | None = None,
    alfred: str | Path | EpisodeSource | bool | None = None,
    splits: Iterable[str] | None = None,
    max_per_type: int = DEFAULT_MAX_PER_TYPE,
    seed: int = 0,
    priors: str | Path | None = None,
    holdout: str | Path | None = None,
    holdout_set: int | None = None,
    include_ood: bool = True,
    progress: bool = True,
    workers: int | None = None,
    executor: str = "local",
    skip_counts: bool = True,
    force: bool = False,
) -> dict[str, Any]:
    """Build a release folder; return its manifest. Raises UsageError/DataError (qagen.plumbing.errors)
    for unusable inputs, before any work, and BuildError for a build that cannot finish.
    ``out`` must be absent or empty unless ``force``: the build is written beside it and
    swapped in when finished (qagen.plumbing.outdir); a second build of the same ``out`` refuses.

    ``source``: the episode source (``qagen.sources.registry.open_source``: ``"alfred:PATH"``,
    ``"plain:PATH"``, a path; None: ALFRED at its default location when there is one); the replay
    folder's episodes are re-ingested from it when its checksums changed. ``False``: use the
    replay folder's episodes as they are (their ingest stamps name the inputs). ``alfred``: the
    same, by the older name. ``splits``: None, the source's splits (ALFRED's, without a source).
    ``executor``: where generation runs (``local`` processes or ``ray``), ``workers`` how many (None: one per
    core); neither changes a byte. ``skip_counts``: write per split, qtype and reason how many
    episodes asked nothing (False: leave them out, as generator 1.0's manifests did). Beside the
    manifest, ``rules.json`` records the rules the build asked by (:mod:`qagen.corpus.rules`)."""
    if executor not in EXECUTORS:
        raise UsageError(f"--executor: unknown executor {executor!r}; expected one of {', '.join(EXECUTORS)}")
    source = one_source(source, alfred)
    splits = check_build_inputs(replay, out, source=source, splits=splits, max_per_type=max_per_type,
                                priors=priors, holdout=holdout, holdout_set=holdout_set, workers=workers,
                                force=force)
    with staged_output(out, force=force) as stage:
        return _build(Path(replay), stage, source=source, splits=splits, max_per_type=max_per_type,
                      seed=seed, priors=priors, holdout=holdout, holdout_set=holdout_set,
                      include_ood=include_ood, progress=progress, workers=workers, executor=executor,
                      skip_counts=skip_counts)


def _build(
    replay: Path,
    out: Path,
    *,
    source: str | Path | EpisodeSource | bool | None,
    splits: list[str],
    max_per_type: int,
    seed: int,
    priors: str | Path | None,
    holdout: str | Path | None,
    holdout_set: int | None,
    include_ood: bool,
    progress: bool,
    workers: int | None,
    executor: str,
    skip_counts: bool,
) -> dict[str, Any]:
    """``build`` in its staging folder ``out``, its inputs checked: the priors, the rows, the
    shards and, last, the manifest."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "manifest.json").unlink(missing_ok=True)  # from here until the end, the folder is not a release
    src = _open_source(source)
    inputs = _source_inputs(replay, splits, src, progress)
    for s in splits:  # before any work: a missing table is the user's error
        require_tables(replay, s)
    hold, hold_info = _holdout_episodes(Path(holdout) if holdout else None, holdout_set)
    # Each split's tables, read once as Arrow; the workers load their chunks' episodes from them.
    tables = {s: SplitTables.read(replay, s, frames=True, state_columns=TABLE_STATE_COLUMNS) for s in splits}
    pa.default_memory_pool().release_unused()  # the reads' buffers: the workers would fork with them
    scans = scan_splits(tables, fit=priors is None, executor=executor, workers=workers, progress=progress)
    if priors is None and not scans["train"].usable:
        raise BuildError("no usable train episodes to compute priors from")
    pri, pools = fit_and_pools(scans, max_per_type, Priors.load(priors) if priors is not None else None,
                               executor=executor, workers=workers, progress=progress)
    for sc in scans.values():  # what generation's workers need not inherit
        sc.fit.clear()
        sc.named.clear()
    pri.save(out / PRIORS_FILE)
    params = GenParams(pri, seed, max_per_type, hold)
    episodes = {s: EpisodeShards(out, s) for s in splits}  # the second config, written as it comes
    try:
        rows = generate_rows(tables, pools, params, episodes=episodes, executor=executor, workers=workers,
                             progress=progress)
        episode_shards = [e for s in splits for e in episodes[s].close()]
    except BaseException:
        for e in episodes.values():  # no file left open (the stage folder goes with the failure)
            e.abort()
        raise
    del tables, pools
    write_json(out / RULES_FILE, build_rules())
    shards, annotation_shards, summaries = _write_splits(out, rows, scans, include_ood, skip_counts)
    for s in splits:
        n = max(scans[s].usable, 1)
        summaries[s]["object_states"] = {k: round(v / n, 2) for k, v in rows[s].object_states.items()}
        del rows[s]
    manifest = {
        "schema_version": SCHEMA_VERSION,
        "generator_version": GENERATOR_VERSION,
        "seed": seed,
        "max_per_type": max_per_type,
        "inputs": _inputs(replay, out, splits, inputs, computed=priors is None),
        "holdout": hold_info,
        "splits": summaries,
        "shards": shards,
        "annotation_shards": annotation_shards,
        "episode_shards": episode_shards,
        "excluded": [x for s in splits for x in scans[s].excluded],
    }
    rooms = named_rooms([r for s in splits for r in scans[s].rooms])
    if rooms:  # scenes whose names do not tell their room type (ALFRED's FloorPlanN all do)
        manifest["rooms"] = rooms
    write_json(out / "manifest.json", manifest)
    return manifest


def named_rooms(episodes) -> dict[str, int]:
    """scene → room type, where the episodes' source names room types (``Episode.room_type``), so
    that what reads only the release (the audit's room baselines) has them; {} where none does."""
    if all(e.room_type is UNSET for e in episodes):
        return {}
    out: dict[str, int] = {}
    for e in sorted(episodes, key=lambda e: e.episode_id):
        if out.setdefault(e.scene, e.room) != e.room:
            raise BuildError(f"scene {e.scene}: episode {e.episode_id} is of room type {e.room}, an "
                             f"episode before it of {out[e.scene]} (a scene has one room type)")
    return dict(sorted(out.items()))


def _inputs(replay: Path, out: Path, splits: list[str], alfred: dict[str, str], computed: bool) -> dict:
    """The manifest's ``inputs``: what the release was built from, by checksum (``alfred``: the
    episode source's inputs, whichever source it was; the name is the one the releases have)."""
    return {
        "alfred": alfred,
        "replay": {s: _replay_input(replay, s) for s in splits},
        "priors": {"path": PRIORS_FILE, "sha256": sha256_file(out / PRIORS_FILE), "computed": computed},
    }


def _replay_input(replay: Path, split: str) -> dict[str, str]:
    """The manifest's record of one split's replay tables: backend, checksums, model version."""
    entry = {"backend": ",".join(replay_backends(replay, split)),
             "states_sha256": sha256_file(states_path(replay, split)),
             "scenes_sha256": sha256_file(scenes_path(replay, split))}
    version = replay_model_version(replay, split)
    return entry | ({"replay_model_version": version} if version else {})


def _write_splits(out: Path, rows: dict[str, SplitRows], scans: dict[str, SplitScan], include_ood: bool,
                  with_skips: bool) -> tuple[list[dict[str, Any]], list[dict[str, Any]], dict[str, Any]]:
    """Every split's question and annotation shards and its manifest summary (the ood split last)."""
    shards, annotations, summaries = [], [], {}
    for s, r in rows.items():
        q, a = write_split(out, s, r.table)
        shards, annotations = shards + q, annotations + a
        summaries[s] = split_summary(r.table, TABLE) | {"excluded": len(scans[s].excluded)}
        if with_skips:
            summaries[s]["skipped"] = r.skipped
    if include_ood:
        table = ood_table()
        q, a = write_split(out, OOD_SPLIT, table)
        shards, annotations = shards + q, annotations + a
        summaries[OOD_SPLIT] = split_summary(table, OOD_QTYPES)
    return shards, annotations, summaries


def _holdout_episodes(path: Path | None, set_id: int | None) -> tuple[dict[str, set[str]], dict | None]:
    if path is None:
        return {}, None
    data = read_json(path)
    sets = [s for s in data.get("sets", []) if s.get("id") == set_id]
    if set_id is None or not sets:
        raise BuildError(f"{path}: sets: no set with id {set_id!r} (pass --holdout-set with one of "
                         f"{[s.get('id') for s in data.get('sets', [])]})")
    eps = {split: set(ids) for split, ids in sets[0].get("episodes", {}).items()}
    return eps, {"file_sha256": sha256_file(path), "set": set_id}


def _open_source(source: Any) -> EpisodeSource | None:
    """The episode source ``build`` was given: False for none, None for ALFRED at its default
    location if it is there."""
    if source is False:
        return None
    if source is not None:
        return open_source(source)
    try:
        return open_source(None)
    except SourceNotFound:
        return None


def _source_inputs(replay: Path, splits: list[str], src: EpisodeSource | None,
                   progress: bool) -> dict[str, str]:
    """Ingest from the episode source when we have it (skipped when unchanged), else trust the
    ingest stamps."""
    if src is not None:
        ingest(src, splits, replay, progress=progress)  # its stamps now hold the checksums: no second hash
    inputs: dict[str, str] = {}
    for s in splits:
        try:
            inputs.update(ingest_stamp(replay, s)["inputs"])
        except FileNotFoundError:
            raise BuildError(f"no episode source and no ingested episodes for {s} in {replay}: "
                             "pass --source PATH (or --alfred PATH)") from None
    return dict(sorted(inputs.items()))


__all__ = ["DICT_COLUMNS", "ROWS_PER_SHARD", "ROW_GROUP_SIZE", "ZSTD_LEVEL", "BuildError",
           "ReplayTablesMissing", "build", "load_split", "split_summary", "write_shards"]
