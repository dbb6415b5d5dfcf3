"""``qagen build``: episodes + replay tables → ``<out>/<split>/part-NNNNN.parquet`` + ``manifest.json``.

Order of writing makes a half-finished build unmistakable: the old manifest is removed
first, shards and ``priors.json`` are written (each atomically), and the manifest, which is
the only thing ``validate`` trusts, comes last. Every output is a pure function of the inputs
and the seed, so a rebuild is byte-identical.
"""

from __future__ import annotations

import gc
import sys
import types
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pyarrow as pa

from .alfred import AlfredNotFound, AlfredSource, default_alfred_path
from .buildcheck import check_build_inputs
from .buildgen import (
    BuildError,
    GenParams,
    SplitEpisodes,
    Workers,
    build_memory_pool,
    load_rows,
    split_summary,
)
from .executor import default_workers
from .fileio import read_json, write_json
from .generate import GENERATOR_VERSION
from .ingest import episodes_path, ingest, ingest_stamp, read_episodes
from .outdir import staged_output
from .priors import Priors, fit_priors
from .schema import (
    OOD_SPLIT,
    QA_SPLITS,
    SCHEMA_VERSION,
)
from .shards import DICT_COLUMNS, ROW_GROUP_SIZE, ROWS_PER_SHARD, ZSTD_LEVEL, sha256_file, write_shards
from .visibility import (
    ReplayTablesMissing,
    load_visibility,
    replay_backends,
    scenes_path,
    states_path,
)

PRIORS_FILE = "priors.json"
_sha256 = sha256_file


def load_split(replay: Path, split: str, progress: bool = False) -> SplitEpisodes:
    """Every ingested episode of a split, usable (with its visibility and facts) or excluded
    with a reason naming the stage and field."""
    if not episodes_path(replay, split).exists():
        raise ReplayTablesMissing(f"{episodes_path(replay, split)} is missing; run `replay` or pass --alfred")
    return load_rows(split, read_episodes(replay, split), load_visibility(replay, split), progress)


def _holdout_episodes(path: Path | None, set_id: int | None) -> tuple[dict[str, set[str]], dict | None]:
    if path is None:
        return {}, None
    data = read_json(path)
    sets = [s for s in data.get("sets", []) if s.get("id") == set_id]
    if set_id is None or not sets:
        raise BuildError(f"{path}: sets: no set with id {set_id!r} (pass --holdout-set with one of "
                         f"{[s.get('id') for s in data.get('sets', [])]})")
    eps = {split: set(ids) for split, ids in sets[0].get("episodes", {}).items()}
    return eps, {"file_sha256": _sha256(path), "set": set_id}


def _alfred_inputs(replay: Path, splits: list[str], alfred: Any, progress: bool) -> dict[str, str]:
    """Ingest from ALFRED when we have it (skipped when unchanged), else trust the ingest stamps."""
    src: AlfredSource | None = None
    if alfred is False:
        src = None
    elif alfred is not None:
        src = alfred if isinstance(alfred, AlfredSource) else AlfredSource(alfred)
    else:
        try:
            src = AlfredSource(default_alfred_path())
        except AlfredNotFound:
            src = None
    if src is not None:
        ingest(src, splits, replay, progress=progress)  # its stamps now hold the checksums: no second hash
    inputs: dict[str, str] = {}
    for s in splits:
        try:
            inputs.update(ingest_stamp(replay, s)["inputs"])
        except FileNotFoundError:
            raise BuildError(f"no ALFRED data and no ingested episodes for {s} in {replay}: "
                             "pass --alfred PATH") from None
    return dict(sorted(inputs.items()))


def build(
    replay: str | Path,
    out: str | Path,
    *,
    alfred: str | Path | AlfredSource | bool | None = None,
    splits: Iterable[str] = QA_SPLITS,
    max_per_type: int = 10,
    seed: int = 0,
    priors: str | Path | None = None,
    holdout: str | Path | None = None,
    holdout_set: int | None = None,
    include_ood: bool = True,
    progress: bool = True,
    workers: int | None = None,
    force: bool = False,
) -> dict[str, Any]:
    """Build a release folder; return its manifest. Raises UsageError/DataError (qagen.errors)
    for unusable inputs, before any work, and BuildError for a build that cannot finish.

    ``alfred``: where ALFRED is (None: the default location when there is one); the replay
    folder's episodes are re-ingested from it when its checksums changed. ``False``: use the
    replay folder's episodes as they are (their ingest stamps name the inputs).

    ``out`` must be absent or empty unless ``force``; the build is written beside it and
    swapped in when finished (qagen.outdir), and a second build of the same ``out`` refuses."""
    splits = check_build_inputs(replay, out, alfred=alfred, splits=splits, max_per_type=max_per_type,
                                priors=priors, holdout=holdout, holdout_set=holdout_set, workers=workers,
                                force=force)
    # A build holds millions of small long-lived objects and makes few reference cycles: the
    # cyclic collector would rescan them over and over (a quarter of the build's time), and in
    # a forked worker its scans would copy every inherited page.
    gc_on = gc.isenabled()
    gc.disable()
    arrow_pool = pa.default_memory_pool()
    pa.set_memory_pool(build_memory_pool())
    try:
        with staged_output(out, force=force) as stage:
            return _build(Path(replay), stage, alfred, splits, max_per_type, seed, priors, holdout,
                          holdout_set, include_ood, progress, workers)
    finally:
        pa.set_memory_pool(arrow_pool)
        if gc_on:
            gc.enable()


def _build(replay: Path, out: Path, alfred, splits, max_per_type, seed, priors, holdout, holdout_set,
           include_ood, progress, workers) -> dict[str, Any]:
    splits = [s for s in QA_SPLITS if s in set(splits)]
    if not splits:
        raise BuildError(f"no QA split selected; expected some of {', '.join(QA_SPLITS)}")
    if max_per_type < 1:
        raise BuildError("--max-per-type must be at least 1")
    if workers is not None and workers < 0:
        raise BuildError("--workers must be 0 (one per core) or more")
    out.mkdir(parents=True, exist_ok=True)
    (out / "manifest.json").unlink(missing_ok=True)  # from here until the end, the folder is not a release

    inputs = _alfred_inputs(replay, splits, alfred, progress)
    for s in splits:  # before any worker starts: a missing table is the user's error, not a worker's
        for p in (episodes_path(replay, s), scenes_path(replay, s), states_path(replay, s)):
            if not p.exists():
                raise ReplayTablesMissing(f"{p} is missing; run `replay --splits {s} --out {replay}` "
                                          "(or pass --alfred for the episodes)")
    if priors is None and "train" not in splits:
        raise BuildError("priors come from train: add train to --splits or pass --priors "
                         "<release>/priors.json")
    hold, hold_info = _holdout_episodes(Path(holdout) if holdout else None, holdout_set)
    shards_of: dict[str, list[dict[str, Any]]] = {}
    summaries: dict[str, Any] = {}
    with Workers(replay, splits, workers or default_workers(), progress, seed,
                 ood_out=out if include_ood else None) as pool:
        loaded = pool.load()
        pri = Priors.load(priors) if priors is not None else fit_priors(loaded["train"].train, max_per_type)
        pri.save(out / PRIORS_FILE)
        pool.start(GenParams(hold, pri, seed, max_per_type))
        for s, (shards, summary) in pool.write(out).items():
            shards_of[s] = shards
            summaries[s] = summary | ({"excluded": len(loaded[s].excluded)} if s in loaded else {})
    shards = [sh for s in [*splits, OOD_SPLIT] for sh in shards_of.get(s, [])]
    summaries = {s: summaries[s] for s in [*splits, OOD_SPLIT] if s in summaries}
    excluded = [x for s in splits for x in loaded[s].excluded]

    manifest = {
        "schema_version": SCHEMA_VERSION,
        "generator_version": GENERATOR_VERSION,
        "seed": seed,
        "max_per_type": max_per_type,
        "inputs": {
            "alfred": inputs,
            "replay": {
                s: {
                    "backend": ",".join(replay_backends(replay, s)),
                    "states_sha256": _sha256(states_path(replay, s)),
                    "scenes_sha256": _sha256(scenes_path(replay, s)),
                }
                for s in splits
            },
            "priors": {"path": PRIORS_FILE, "sha256": _sha256(out / PRIORS_FILE),
                       "computed": priors is None},
        },
        "holdout": hold_info,
        "splits": summaries,
        "shards": shards,
        "excluded": excluded,
    }
    write_json(out / "manifest.json", manifest)
    return manifest


__all__ = ["BuildError", "DICT_COLUMNS", "ROWS_PER_SHARD", "ROW_GROUP_SIZE", "ZSTD_LEVEL", "build",
           "load_split", "split_summary", "write_shards"]


class _CallableModule(types.ModuleType):
    """``qagen.build`` names this module once it is imported; calling it calls :func:`build`."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return build(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
