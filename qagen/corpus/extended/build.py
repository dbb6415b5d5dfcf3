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
import pyarrow.compute as pc

from qagen.corpus.build import PRIORS_FILE, _inputs, _open_source, _source_inputs
from qagen.corpus.counts import skip_counts, split_summary
from qagen.corpus.episode_rows import write_episode_shards
from qagen.corpus.generate import GENERATOR_VERSION
from qagen.corpus.load import load_split
from qagen.corpus.priors import Priors
from qagen.corpus.rows import sort_by_question_id
from qagen.corpus.rules import build_rules
from qagen.corpus.shards import write_split
from qagen.plumbing.executor import map_items
from qagen.plumbing.fileio import write_json
from qagen.plumbing.nogc import without_cyclic_gc
from qagen.plumbing.outdir import staged_output
from qagen.plumbing.releases import RULES_FILE, record_config
from qagen.plumbing.schema import SCHEMA_VERSION
from qagen.sources.replay_tables import require_tables

from . import CONFIG, NAMES, TYPES, known
from .detail import load_details
from .split_gen import init_work, split_task

# The extended types' rules; 1.1: take_out only where exactly one object came out of the container type
EXTENDED_VERSION = "1.1"
SPLITS = ("train", "valid_seen", "valid_unseen")


def split_rows(replay: Path, split: str, priors: Priors, seed: int, progress: bool = False):
    """One split's rows (a table in question_id order), its loaded episodes and per type why
    episodes offered nothing, drawn in this process."""
    table, se, skipped, _ = generate_splits(replay, [split], priors, seed, progress=progress, workers=1,
                                            episodes=False)[split]
    return table, se, skipped


def generate_splits(replay: Path, splits: list[str], priors: Priors, seed: int, *, progress: bool = False,
                    workers: int | None = None, executor: str = "local",
                    episodes: bool = True) -> dict[str, tuple[pa.Table, Any, dict, pa.Table | None]]:
    """Per split: its rows (in question_id order), its loaded episodes, per type why episodes offered
    nothing and (with ``episodes``) the episodes config rows of the episodes it asks. The types'
    draws and the episodes rows are tasks on the executor (:mod:`.split_gen`); the bytes are the
    same for any number of workers."""
    loaded = {s: load_split(replay, s, progress) for s in splits}
    work = {"splits": loaded, "details": {s: load_details(replay, s) for s in splits}, "priors": priors,
            "seed": seed, "replay": replay}
    # the costliest first (seen_by draws most candidates; train is most of the episodes), so that
    # the workers finish together
    slow = [i for i, t in enumerate(TYPES) if t.name == "seen_by"]
    items = [(kind, s, i) for s in sorted(splits, key=lambda s: -len(loaded[s].usable))
             for kind, i in [*(("type", i) for i in slow), *([("episodes", 0)] if episodes else []),
                             *(("type", i) for i in range(len(TYPES)) if i not in slow)]]
    try:
        done = dict(zip(items, map_items(split_task, items, workers=workers, executor=executor,
                                         desc="extended", progress=progress, chunksize=1, unit="tasks",
                                         initializer=init_work, initargs=(work,)), strict=True))
    finally:
        init_work({})  # an in-process run leaves nothing behind
    out = {}
    for s in splits:
        parts = [done["type", s, i] for i in range(len(TYPES))]
        table = sort_by_question_id(pa.concat_tables([p[0] for p in parts]))
        why: list[dict[str, str]] = [{} for _ in loaded[s].usable]
        for t, (_, reasons) in zip(TYPES, parts, strict=True):
            for e, reason in reasons:
                why[e][t.name] = reason
        ep_rows = done.get(("episodes", s, 0))
        if ep_rows is not None:  # an episode's states only where it asks
            ep_rows = ep_rows.filter(pc.is_in(ep_rows.column("episode_id"),
                                              value_set=pc.unique(table.column("episode_id"))))
        out[s] = (table, loaded[s], skip_counts(why), ep_rows)
    return out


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
        shards, annotation_shards, summaries, excluded, episode_shards = [], [], {}, [], []
        generated = generate_splits(replay, splits, pri, seed, progress=progress, workers=workers,
                                    executor=executor)
        for s in splits:
            table, se, skipped, ep_rows = generated[s]
            q, a = write_split(stage, s, table)
            shards, annotation_shards = shards + q, annotation_shards + a
            # the episodes config the rows' evidence_states index, as the nine types' build writes it
            episode_shards += write_episode_shards(stage, s, ep_rows)
            summaries[s] = split_summary(table, NAMES) | {"excluded": len(se.excluded), "skipped": skipped}
            excluded += se.excluded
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


__all__ = ["EXTENDED_VERSION", "SPLITS", "build_extended", "generate_splits", "split_rows"]
