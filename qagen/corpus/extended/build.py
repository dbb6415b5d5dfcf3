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

import hashlib
from pathlib import Path
from typing import Any

import pyarrow as pa

from qagen.corpus.build import PRIORS_FILE, _inputs, _open_source, _source_inputs
from qagen.corpus.counts import skip_counts, split_summary
from qagen.corpus.episode_rows import episode_table, write_episode_shards
from qagen.corpus.generate import GENERATOR_VERSION, episode_rng
from qagen.corpus.load import load_split
from qagen.corpus.priors import Priors
from qagen.corpus.questions import Context, NoQuestion
from qagen.corpus.questions.base import EvidenceContext
from qagen.corpus.rows import row_dict, sort_by_question_id
from qagen.corpus.rules import build_rules
from qagen.corpus.shards import write_split
from qagen.plumbing.fileio import write_json
from qagen.plumbing.nogc import without_cyclic_gc
from qagen.plumbing.outdir import staged_output
from qagen.plumbing.releases import RULES_FILE, record_config
from qagen.plumbing.schema import QA_ARROW_SCHEMA, SCHEMA_VERSION
from qagen.sources.frames import source_frames
from qagen.sources.replay_tables import require_tables

from . import CONFIG, NAMES, TYPES, known
from .base import select
from .detail import load_details

# The extended types' rules; 1.1: take_out only where exactly one object came out of the container type
EXTENDED_VERSION = "1.1"
SPLITS = ("train", "valid_seen", "valid_unseen")


def split_rows(replay: Path, split: str, priors: Priors, seed: int, progress: bool = False):
    """One split's rows (a table in question_id order), its loaded episodes and per type why
    episodes offered nothing."""
    se = load_split(replay, split, progress)
    details = load_details(replay, split)
    units: dict[str, list] = {t.name: [] for t in TYPES}
    why: list[dict[str, str]] = []
    for e, u in enumerate(se.usable):
        ep = u.episode
        streams = episode_rng(seed, f"{CONFIG}/{ep.episode_id}").spawn(len(TYPES))
        skipped = {}
        for t, rng in zip(TYPES, streams, strict=True):
            ctx = Context(u.facts, u.visibility, rng, t.record.cap(0), priors.room(u.visibility.room), None,
                          {"detail": details[ep.episode_id]}, qtype=t.name)
            try:
                units[t.name] += [(e, x) for x in t.units(ctx)]
            except NoQuestion as no:
                skipped[t.name] = no.reason
        why.append(skipped)
    rows = []
    for t in TYPES:
        rng = episode_rng(seed, f"{CONFIG}/{split}/{t.name}")
        kept = select(units[t.name], t.classes, t.record.spec.most or 10, rng)
        per_episode: dict[int, list] = {}
        for e, q in kept:
            per_episode.setdefault(e, []).append(q)
        for e, qs in sorted(per_episode.items()):
            ep = se.usable[e].episode
            # numbered in a seeded order that knows nothing of the answer: sorted by (question,
            # answer), k told the answer of a type with few rows per episode (object states: k of n
            # gave 0.62 on valid_seen)
            qs.sort(key=lambda q: hashlib.sha256(f"{seed}:{ep.episode_id}:{q.question}".encode()).digest())
            ev = EvidenceContext(se.usable[e].facts, se.states[ep.episode_id])
            rows += [row_dict(ep, q, k, t.record.evidence_states(q, ev)) for k, q in enumerate(qs)]
    table = sort_by_question_id(pa.Table.from_pylist(rows, schema=QA_ARROW_SCHEMA))
    return table, se, skip_counts(why)


@without_cyclic_gc
def build_extended(replay: str | Path, out: str | Path, *, priors: str | Path, splits=SPLITS, seed: int = 0,
                   progress: bool = False, force: bool = False, source: Any = False) -> dict[str, Any]:
    """Write ``<out>/extended/`` from the replay folder and a release's ``priors.json`` (the room
    types' object universes); return its manifest. ``source``: the episode source whose frames the
    episodes config names, as ``build``'s (None: ALFRED at its default location if it is there;
    False: none, the frames are null)."""
    replay, folder = Path(replay), Path(out) / CONFIG
    splits = list(splits)
    for s in splits:
        require_tables(replay, s)
    pri = Priors.load(priors)
    src = _open_source(source)
    with known(), staged_output(folder, force=force) as stage:
        stage.mkdir(parents=True, exist_ok=True)
        inputs = _source_inputs(replay, splits, None, progress)
        pri.save(stage / PRIORS_FILE)
        write_json(stage / RULES_FILE, build_rules())  # the extended types' own caps among them
        shards, annotation_shards, summaries, excluded, episode_shards = [], [], {}, [], []
        for s in splits:
            table, se, skipped = split_rows(replay, s, pri, seed, progress)
            q, a = write_split(stage, s, table)
            shards, annotation_shards = shards + q, annotation_shards + a
            # the episodes config the rows' evidence_states index, as the nine types' build writes it
            asked = set(table.column("episode_id").to_pylist())  # an episode's states only where it asks
            episode_shards += write_episode_shards(
                stage, s, episode_table(replay, s, [u for u in se.usable if u.episode.episode_id in asked],
                                        source_frames(src, s) if src is not None else None))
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


__all__ = ["EXTENDED_VERSION", "SPLITS", "build_extended", "split_rows"]
