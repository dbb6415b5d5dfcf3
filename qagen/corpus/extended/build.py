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
from qagen.corpus.episode_rows import EPISODE_STATE_COLUMNS, EpisodeShards
from qagen.corpus.generate import GENERATOR_VERSION
from qagen.corpus.load import LOAD_STATE_COLUMNS, SplitTables
from qagen.corpus.priors import Priors
from qagen.corpus.rows import EPISODE_COLUMNS, sort_by_question_id
from qagen.corpus.rules import build_rules
from qagen.corpus.shards import write_split
from qagen.corpus.visibility import SCENE_COLUMNS as LOAD_SCENE_COLUMNS
from qagen.plumbing.executor import iter_items
from qagen.plumbing.fileio import write_json
from qagen.plumbing.ipc import unpack
from qagen.plumbing.nogc import without_cyclic_gc
from qagen.plumbing.outdir import staged_output
from qagen.plumbing.releases import RULES_FILE, record_config
from qagen.plumbing.schema import SCHEMA_VERSION
from qagen.sources.replay_tables import require_tables

from . import CONFIG, NAMES, TYPES, known
from .detail import DETAIL_SCENE_COLUMNS, DETAIL_STATE_COLUMNS
from .split_gen import Sketches, draw_task, init_work, kept_rows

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
    are written. One map over chunks of episodes on the executor draws (:mod:`.split_gen`); each
    split is balanced in this process once its chunks are in, while the workers draw the next
    split's. The bytes are the same for any number of workers and any chunking."""
    tables = {s: SplitTables.read(replay, s, frames=episodes is not None, state_columns=STATE_COLUMNS,
                                  scene_columns=SCENE_COLUMNS) for s in splits}
    pa.default_memory_pool().release_unused()  # the reads' buffers: the workers would fork with them
    # the largest split first: it is balanced here while the workers draw the others
    order = sorted(splits, key=lambda s: -len(tables[s]))
    items = [(s, lo, min(lo + CHUNK, len(tables[s]))) for s in order
             for lo in range(0, len(tables[s]), CHUNK)]
    left = {s: sum(1 for it in items if it[0] == s) for s in splits}
    work = {"tables": tables, "priors": priors, "seed": seed, "episodes": episodes is not None}
    drawn = {s: _Drawn() for s in splits}
    out = {}
    try:
        for (s, _, _), d in zip(items, iter_items(draw_task, items, workers=workers, executor=executor,
                                                  desc="extended", progress=progress, chunksize=1,
                                                  count=lambda it: it[2] - it[1], initializer=init_work,
                                                  initargs=(work,)), strict=True):
            drawn[s].add(d)
            left[s] -= 1
            if not left[s]:
                out[s] = drawn.pop(s).finish(s, seed, episodes[s] if episodes is not None else None)
    finally:
        init_work({})  # an in-process run leaves nothing behind
    for s in drawn:  # a split without episodes
        out[s] = drawn[s].finish(s, seed, episodes[s] if episodes is not None else None)
    return out


class _Drawn:
    """A split's draw, gathered chunk by chunk (:func:`~.split_gen.draw_task`), then balanced."""

    def __init__(self) -> None:
        self.episodes: list[tuple] = []
        self.excluded: list[dict[str, str]] = []
        self.why: list[dict[str, str]] = []
        self.sketches = [Sketches() for _ in TYPES]
        self.candidates: list[list[bytes]] = [[] for _ in TYPES]
        self.episode_rows: list[bytes] = []

    def add(self, d: dict[str, Any]) -> None:
        e0 = len(self.episodes)
        self.episodes += d["episodes"]
        self.excluded += d["excluded"]
        self.why += [{} for _ in d["episodes"]]
        for ti, t in enumerate(TYPES):
            self.sketches[ti].extend(d["sketches"][ti], e0)
            self.candidates[ti].append(d["candidates"][ti])
            for e, reason in d["why"][ti]:
                self.why[e0 + e][t.name] = reason
        if d["episode_rows"] is not None:
            self.episode_rows.append(d["episode_rows"])

    def finish(self, split: str, seed: int, shards: EpisodeShards | None):
        """The split's rows (in question_id order), its excluded episodes and per type why episodes
        offered nothing; the episodes config rows of the episodes asked written to ``shards``."""
        typed, asked = [], set()
        for ti in range(len(TYPES)):
            rows, on = kept_rows(ti, split, self.sketches[ti], self.candidates[ti], self.episodes, seed)
            self.candidates[ti] = []
            typed.append(rows)
            asked.update(self.episodes[e][EPISODE_COLUMNS.index("episode_id")] for e in on.tolist())
        if shards is not None:
            value_set = pa.array(sorted(asked), pa.string())
            for b in self.episode_rows:
                t = unpack(b)
                shards.add(t.filter(pc.is_in(t.column("episode_id"), value_set=value_set)))
        table = sort_by_question_id(pa.concat_tables(typed))
        excluded = sorted(self.excluded, key=lambda x: (x["task_path"], x["episode_id"]))
        return table, excluded, skip_counts(self.why)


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
        # the episodes config the rows' evidence_states index, as the nine types' build writes it
        streams = {s: EpisodeShards(stage, s) for s in splits}
        try:
            generated = generate_splits(replay, splits, pri, seed, progress=progress, workers=workers,
                                        executor=executor, episodes=streams)
        except BaseException:
            for st in streams.values():
                st.abort()
            raise
        for s in splits:
            table, exc, skipped = generated[s]
            q, a = write_split(stage, s, table)
            shards, annotation_shards = shards + q, annotation_shards + a
            episode_shards += streams[s].close()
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


__all__ = ["EXTENDED_VERSION", "SPLITS", "build_extended", "generate_splits", "split_rows"]
