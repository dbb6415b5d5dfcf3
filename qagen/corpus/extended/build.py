"""``qagen build --config extended``: the extended types' rows of every split, written to
``<out>/extended/`` as a release-shaped folder (``<split>/part-*.parquet``, ``priors.json``,
``manifest.json`` with ``"config": "extended"``), which ``validate``, ``audit`` and ``stats`` read
as they read the nine types' release. Where ``<out>`` is a release of the nine types (its
``manifest.json`` written first, as ``make release`` does), its manifest then names the folder
(``configs.extended``, with the sha256 of the folder's manifest): one release carries both configs.

Per split: each usable episode offers every type's sure candidates (its units, drawn from the
episode's own generator), then :func:`~qagen.corpus.extended.base.select` balances the split per
type. The nine types' build is not touched: the same inputs give the same bytes there, and a
rebuild of this folder gives the same bytes here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa

from qagen.corpus.build import PRIORS_FILE, _inputs, _open_source, _source_inputs
from qagen.corpus.counts import skip_counts, split_summary
from qagen.corpus.episode_rows import EPISODE_STATE_COLUMNS, EpisodeShards
from qagen.corpus.generate import GENERATOR_VERSION
from qagen.corpus.load import LOAD_STATE_COLUMNS, SplitTables
from qagen.corpus.priors import Priors
from qagen.corpus.rows import sort_by_question_id
from qagen.corpus.rules import build_rules
from qagen.corpus.shards import write_split
from qagen.corpus.visibility import SCENE_COLUMNS as LOAD_SCENE_COLUMNS
from qagen.plumbing.executor import iter_items
from qagen.plumbing.fileio import write_json
from qagen.plumbing.ipc import unpack
from qagen.plumbing.nogc import without_cyclic_gc
from qagen.plumbing.outdir import staged_output
from qagen.plumbing.releases import RULES_FILE, record_config
from qagen.plumbing.schema import QA_ARROW_SCHEMA, SCHEMA_VERSION
from qagen.sources.replay_tables import require_tables

from . import CONFIG, NAMES, TYPES, known
from .detail import DETAIL_SCENE_COLUMNS, DETAIL_STATE_COLUMNS
from .split_gen import Sketches, init_work, rows_task, select_task, units_task

# The extended types' rules; 1.1: take_out only where exactly one object came out of the container type
EXTENDED_VERSION = "1.1"
SPLITS = ("train", "valid_seen", "valid_unseen")
# What the build reads of the states and the scenes: what loading an episode, its detail and its
# episodes config rows read.
STATE_COLUMNS = list(dict.fromkeys([*LOAD_STATE_COLUMNS, *DETAIL_STATE_COLUMNS, *EPISODE_STATE_COLUMNS]))
SCENE_COLUMNS = list(dict.fromkeys([*LOAD_SCENE_COLUMNS, *DETAIL_SCENE_COLUMNS]))


CHUNK = 256  # episodes per task, as the nine's build


def split_rows(replay: Path, split: str, priors: Priors, seed: int, progress: bool = False):
    """One split's rows (a table in question_id order), its excluded episodes and per type why
    episodes offered nothing, drawn in this process."""
    return generate_splits(replay, [split], priors, seed, progress=progress, workers=1)[split]


def generate_splits(replay: Path, splits: list[str], priors: Priors, seed: int, *, progress: bool = False,
                    workers: int | None = None, executor: str = "local",
                    episodes: dict[str, EpisodeShards] | None = None
                    ) -> dict[str, tuple[pa.Table, list[dict[str, str]], dict]]:
    """Per split: its rows (in question_id order), its excluded episodes and per type why episodes
    offered nothing; ``episodes``: per split, where the episodes config rows of the episodes it asks
    are written as they come. Two maps over chunks of episodes on the executor and, between them,
    one over the (split, type) pairs that balances each type over its split (:mod:`.split_gen`);
    the bytes are the same for any number of workers and any chunking."""
    tables = {s: SplitTables.read(replay, s, frames=episodes is not None, state_columns=STATE_COLUMNS,
                                  scene_columns=SCENE_COLUMNS) for s in splits}
    pa.default_memory_pool().release_unused()  # the reads' buffers: the workers would fork with them
    items = [(s, lo, min(lo + CHUNK, len(t))) for s, t in tables.items() for lo in range(0, len(t), CHUNK)]
    work = {"tables": tables, "priors": priors, "seed": seed, "episodes": episodes is not None}
    sketches = {s: [Sketches() for _ in TYPES] for s in splits}
    why: dict[str, list[dict[str, str]]] = {s: [] for s in splits}
    excluded: dict[str, list[dict[str, str]]] = {s: [] for s in splits}
    first: dict[tuple[str, int], int] = {}
    drawn = _map(units_task, items, work, "extended: draw", executor, workers, progress)
    for (s, lo, _), (n, exc, sk, reasons) in zip(items, drawn, strict=True):
        first[s, lo] = e0 = len(why[s])
        why[s] += [{} for _ in range(n)]
        excluded[s] += exc
        for ti, t in enumerate(TYPES):
            sketches[s][ti].extend(sk[ti], e0)
            for e, reason in reasons[ti]:
                why[s][e0 + e][t.name] = reason
    # the costliest first (seen_by has most units; train is most of the episodes), so that the
    # workers finish together
    size = {(s, ti): len(sk) for s in splits for ti, sk in enumerate(sketches[s])}
    order = sorted(size, key=lambda it: -size[it])
    kept = {s: [None] * len(TYPES) for s in splits}
    for (s, ti), k in zip(order, _map(select_task, order, work | {"sketches": sketches}, "extended: balance",
                                      executor, workers, progress, count=lambda _: 1, unit="types"),
                          strict=True):
        kept[s][ti] = k
    del sketches
    parts: dict[str, list[list[pa.Table]]] = {s: [[] for _ in TYPES] for s in splits}
    made = _map(rows_task, items, work | {"kept": kept, "first": first}, "extended: rows", executor, workers,
                progress)
    for (s, _, _), (typed, ep_rows) in zip(items, made, strict=True):
        for ti, packed in enumerate(typed):
            parts[s][ti].append(unpack(packed))
        if episodes is not None:
            episodes[s].add(unpack(ep_rows))
    out = {}
    for s in splits:
        typed = [pa.concat_tables(p) if p else QA_ARROW_SCHEMA.empty_table() for p in parts.pop(s)]
        table = sort_by_question_id(pa.concat_tables(typed))
        exc = sorted(excluded[s], key=lambda x: (x["task_path"], x["episode_id"]))
        out[s] = (table, exc, skip_counts(why[s]))
    return out


def _map(fn, items, work, desc, executor, workers, progress, count=lambda it: it[2] - it[1],
         unit="episodes"):
    try:
        yield from iter_items(fn, items, workers=workers, executor=executor, desc=desc, progress=progress,
                              chunksize=1, count=count, unit=unit, initializer=init_work, initargs=(work,))
    finally:
        init_work({})  # an in-process run leaves nothing behind


@without_cyclic_gc
def build_extended(replay: str | Path, out: str | Path, *, priors: str | Path, splits=SPLITS, seed: int = 0,
                   progress: bool = False, force: bool = False, source: Any = False,
                   workers: int | None = None, executor: str = "local") -> dict[str, Any]:
    """Write ``<out>/extended/`` from the replay folder and a release's ``priors.json`` (the room
    types' object universes); return its manifest. ``source``: as ``build``'s, the episode source
    the replay folder's episodes are re-ingested from when its files changed (None: ALFRED at its
    default location if it is there; False: the ingested episodes as they are); the episodes config
    names the frames ingest recorded. ``workers``/``executor``: where the types are drawn (the same
    bytes for any)."""
    replay, folder = Path(replay), Path(out) / CONFIG
    splits = list(splits)
    for s in splits:
        require_tables(replay, s)
    pri = Priors.load(priors)
    src = _open_source(source)
    with known(), staged_output(folder, force=force) as stage:
        stage.mkdir(parents=True, exist_ok=True)
        inputs = _source_inputs(replay, splits, src, progress)
        pri.save(stage / PRIORS_FILE)
        write_json(stage / RULES_FILE, build_rules())  # the extended types' own caps among them
        shards, annotation_shards, summaries, excluded = [], [], {}, []
        # the episodes config the rows' evidence_states index, as the nine types' build writes it
        episodes = {s: EpisodeShards(stage, s) for s in splits}
        try:
            generated = generate_splits(replay, splits, pri, seed, progress=progress, workers=workers,
                                        executor=executor, episodes=episodes)
            episode_shards = [e for s in splits for e in episodes[s].close()]
        except BaseException:
            for e in episodes.values():  # no file left open (the stage folder goes with the failure)
                e.abort()
            raise
        for s in splits:
            table, exc, skipped = generated.pop(s)
            q, a = write_split(stage, s, table)
            shards, annotation_shards = shards + q, annotation_shards + a
            summaries[s] = split_summary(table, NAMES) | {"excluded": len(exc), "skipped": skipped}
            excluded += exc
        manifest = {
            "schema_version": SCHEMA_VERSION,
            "generator_version": GENERATOR_VERSION,
            "config": CONFIG,
            "extended_version": EXTENDED_VERSION,
            "seed": seed,
            "max_per_type": max(t.record.spec.most or 0 for t in TYPES),
            "inputs": _inputs(replay, stage, splits, inputs, computed=False),
            "holdout": None,
            "splits": summaries,
            "shards": shards,
            "annotation_shards": annotation_shards,
            "episode_shards": episode_shards,
            "excluded": excluded,
        }
        write_json(stage / RULES_FILE, build_rules())
        write_json(stage / "manifest.json", manifest)
    if (Path(out) / "manifest.json").is_file():  # a release of the nine types: it carries this config
        record_config(out, CONFIG)
    return manifest


__all__ = ["CHUNK", "EXTENDED_VERSION", "SPLITS", "build_extended", "generate_splits", "split_rows"]
