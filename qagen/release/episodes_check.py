"""``validate``'s checks of the episodes config and of every row's evidence against it.

The episode shards (``manifest.json``'s ``episode_shards``) are held to their checksums, row
counts and :data:`~qagen.plumbing.schema.EPISODE_ARROW_SCHEMA`, in (episode_id, state_idx) order with
each episode's states numbered 0..n-1. Each question row's ``evidence_states`` are then read
against its episode's rows, with no source but the release: states of the episode; none for a
sure absence ("no"); otherwise what the rule its type's record names says
(:data:`~qagen.plumbing.qtypes.EvidenceRule`: for an object answer exactly the states whose
``seen_types`` hold it; for an action answer exactly the states of the step it names; for a
temporal answer the states of one other step, before or after the named one; for a summary every
state; ...). A type whose record names no rule is a problem, never a row let pass. The rows are
certified in chunks on arrays (:mod:`qagen.release.evidence_arrays`); the ones left open are read
one at a time here, which words each problem. ``validate --replay``
checks the same evidence against the replay itself (:func:`qagen.release.rederive.check_evidence`).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from qagen.plumbing.qtypes import SPECS
from qagen.plumbing.schema import EPISODE_ARROW_SCHEMA, EPISODES_DIR, OOD_SPLIT
from qagen.plumbing.text import words_of_type

from .evidence_arrays import EpisodeArrays, certified


def read_episode_shards(root: Path, manifest: dict[str, Any], report, safe) -> pa.Table | None:
    """The episode rows the manifest lists, each shard checked (None when the release has none)."""
    entries = manifest.get("episode_shards")
    if entries is None:
        return None
    tables, listed = [], set()
    for sh in entries:
        p = safe(root, sh["path"])
        if p is None:
            report.add(f"episode shard path {sh['path']!r} escapes the release folder")
            continue
        listed.add(p)
        if not p.is_file():
            report.add(f"{sh['path']}: missing")
            continue
        data = p.read_bytes()
        if hashlib.sha256(data).hexdigest() != sh["sha256"]:
            report.add(f"{sh['path']}: sha256 differs from the manifest")
            continue
        t = pq.read_table(pa.BufferReader(data))
        if t.num_rows != sh["rows"]:
            report.add(f"{sh['path']}: {t.num_rows} rows, manifest says {sh['rows']}")
        if not t.schema.remove_metadata().equals(EPISODE_ARROW_SCHEMA):
            report.add(f"{sh['path']}: columns {t.schema.names} / types differ from the episodes schema")
            continue
        if pc.any(pc.not_equal(t.column("split"), sh["split"])).as_py():
            report.add(f"{sh['path']}: rows of another split in a {sh['split']} shard")
        tables.append(t)
    for stray in sorted((root / EPISODES_DIR).glob("*/part-*.parquet")):
        if stray.resolve() not in listed:
            report.add(f"{stray.relative_to(root)}: an episode shard the manifest does not list")
    if not tables:
        return pa.Table.from_pylist([], schema=EPISODE_ARROW_SCHEMA)
    return pa.concat_tables(tables)


# (split, episode_id) → (plan step per state, type → states where surely seen)
_Index = dict[tuple[str, str], tuple[list[int], dict[str, set[int]]]]
# (split, episode_id) → its runs of rows in the episodes table, in order
_Spans = dict[tuple[str, str], list[tuple[int, int]]]


def _episode_spans(episodes: pa.Table, report) -> _Spans:
    """Where each episode's states are, the rows checked for order: each split's rows in
    (episode_id, state_idx) order (the splits themselves come in the manifest's order) and each
    episode's states numbered 0, 1, ... in turn; {} (and the first row out of place, in
    ``report``) where not. On integer arrays and one Python step per episode, not per state."""
    n = episodes.num_rows
    if not n:
        return {}
    split, eid = (episodes.column(c).combine_chunks() for c in ("split", "episode_id"))
    k = episodes.column("state_idx").to_numpy()
    new = np.ones(n, bool)  # a row that starts a run: the first, or another split or episode than the last
    new[1:] = pc.or_(pc.not_equal(split[1:], split[:-1]), pc.not_equal(eid[1:], eid[:-1])).to_numpy(
        zero_copy_only=False)
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], n)
    runs = list(zip(split.take(starts).to_pylist(), eid.take(starts).to_pylist(), strict=True))
    spans: _Spans = {}
    base = np.zeros(len(starts), np.int64)  # states before the run (0 unless its split recurs)
    problem = None
    for j, key in enumerate(runs):
        had = spans.setdefault(key, [])
        base[j] = sum(hi - lo for lo, hi in had)
        had.append((int(starts[j]), int(ends[j])))
        lo = int(starts[j])
        if problem is None and j and runs[j - 1][0] == key[0] and key[1] < runs[j - 1][1]:
            problem = (lo, "order")
        elif problem is None and k[lo] != base[j]:
            problem = (lo, int(base[j]))
    want = np.repeat(base - starts, ends - starts) + np.arange(n)  # base + the row's place in its run
    off = np.flatnonzero((k != want) & ~new)
    if off.size and (problem is None or off[0] < problem[0]):
        i = int(off[0])
        problem = (i, "order" if k[i] < want[i] else int(want[i]))
    if problem is None:
        return spans
    i, due = problem
    sp, e = split[i].as_py(), eid[i].as_py()
    if due == "order":
        report.add(f"episodes/{sp}: rows not in (episode_id, state_idx) order at {e} state {k[i]}")
    else:
        report.add(f"episodes/{sp}: episode {e}: state {k[i]} where state {due} was due")
    return {}


def _episode_index(episodes: pa.Table, spans: _Spans, keys) -> _Index:
    """The plan step of each state and the states where each type is surely seen, of the
    episodes ``keys`` (those in ``spans``)."""
    out: _Index = {}
    for key in keys:
        steps: list[int] = []
        seen_at: dict[str, set[int]] = {}
        for lo, hi in spans.get(key, ()):
            part = episodes.slice(lo, hi - lo)
            for h, seen in zip(part.column("high_idx").to_pylist(), part.column("seen_types").to_pylist(),
                               strict=True):
                for t in seen:
                    seen_at.setdefault(t, set()).add(len(steps))
                steps.append(h)
        out[key] = (steps, seen_at)
    return out


def _seen_type(r) -> str:
    # yes/no names one type; either/or's answer is the phrase of the type seen
    return next((o for o in r["objects"] if words_of_type(o) == r["answer"]), r["objects"][0])


def _seen(r, steps, seen_at) -> list[int]:
    return sorted(seen_at.get(_seen_type(r), ()))


def _step_states(steps: list[int], h: int) -> list[int]:
    return [k for k in range(len(steps)) if steps[k] == h]


def _side_step(r, steps, ev) -> bool:
    hs = {steps[k] for k in ev}
    h = hs.pop() if len(hs) == 1 else r["high_idx"]
    side = h != r["high_idx"] and (h < r["high_idx"]) == r["qtype"].endswith("before")
    return side and ev == _step_states(steps, h)


def _two_steps(steps, ev) -> bool:
    hs = sorted({steps[k] for k in ev})
    return len(hs) == 2 and ev == sorted(_step_states(steps, hs[0]) + _step_states(steps, hs[1]))


def _seen_before_step(r, steps, seen_at) -> list[int]:
    k0 = steps.index(r["high_idx"]) if r["high_idx"] in steps else 0
    return [k for k in sorted(seen_at.get(r["objects"][0], ())) if k < k0]


def _seen_in_step(r, steps, seen_at) -> list[int]:
    seen = seen_at.get(r["objects"][0], set())
    return [k for k in _step_states(steps, r["high_idx"]) if k in seen]


# Each rule of :data:`qagen.plumbing.qtypes.EvidenceRule`: whether a row's evidence (ascending
# states of its episode, not a "no") is what its rule says, and the problem to report if not.
_RULES = {
    "seen": (lambda r, steps, seen_at, ev: ev == _seen(r, steps, seen_at),
             lambda r: f"evidence_states are not the states where {_seen_type(r)} is surely seen"),
    "named_step": (lambda r, steps, seen_at, ev: ev == _step_states(steps, r["high_idx"]),
                   lambda r: f"evidence_states are not the states of plan step {r['high_idx']}"),
    "side_step": (lambda r, steps, seen_at, ev: _side_step(r, steps, ev),
                  lambda r: "evidence_states are not one step's states on the answer's side of the "
                            "named step"),
    "two_steps": (lambda r, steps, seen_at, ev: _two_steps(steps, ev),
                  lambda r: "evidence_states are not every state of two plan steps"),
    "seen_before_step": (lambda r, steps, seen_at, ev: ev == _seen_before_step(r, steps, seen_at),
                         lambda r: f"evidence_states are not the states before plan step {r['high_idx']} "
                                   f"where {r['objects'][0]} is surely seen"),
    "seen_in_step": (lambda r, steps, seen_at, ev: ev == _seen_in_step(r, steps, seen_at),
                     lambda r: f"evidence_states are not the states of plan step {r['high_idx']} "
                               f"where {r['objects'][0]} is surely seen"),
    "every_state": (lambda r, steps, seen_at, ev: ev == list(range(len(steps))),
                    lambda r: "a summary's evidence is every state of the episode"),
    "none": (lambda r, steps, seen_at, ev: not ev, lambda r: "its type's rows have no evidence"),
}


def _problem(r: dict[str, Any], steps: list[int], seen_at: dict[str, set[int]]) -> str | None:
    ev, n = r["evidence_states"], len(steps)
    if ev != sorted(set(ev)) or any(not 0 <= k < n for k in ev):
        return f"evidence_states {ev[:6]}: not ascending states of the episode (it has {n})"
    if r["answer"] == "no":
        return None if not ev else "evidence for a 'no' (a sure absence has none)"
    # the rule is the type's record's, whichever category it has or whenever it was registered
    rule = SPECS[r["qtype"]].evidence if r["qtype"] in SPECS else None
    if rule is None:
        return f"question type {r['qtype']!r}: its record names no evidence rule to check evidence_states by"
    holds, why = _RULES[rule]
    return None if holds(r, steps, seen_at, ev) else why(r)


CHUNK = 32768  # question rows per task of the evidence check
_work: dict[str, Any] = {}  # in a worker: the episode index and the rows (set by _init)


def _init(work: dict[str, Any]) -> None:
    global _work
    _work = work


def _check_chunk(item: tuple[int, int]) -> tuple[list[str], set[tuple[str, str]], int]:
    """The problems of question rows ``lo:hi`` in row order, the episodes they ask, rows checked.
    The rows certified on arrays (:func:`~qagen.release.evidence_arrays.certified`) hold; the
    others are read one at a time, which words each problem."""
    lo, hi = item
    table = _work["table"].slice(lo, hi - lo)
    ok = certified(table, _work["arrays"])
    held = table.filter(pa.array(ok)).group_by(["split", "episode_id"]).aggregate([])
    asked = set(zip(held.column("split").to_pylist(), held.column("episode_id").to_pylist(), strict=True))
    rows = table.take(pa.array(np.flatnonzero(~ok))).to_pylist()
    spans = _work["spans"]
    keys = {(r["split"], r["episode_id"]) for r in rows} & spans.keys()
    index = _episode_index(_work["episodes"], spans, sorted(keys))
    problems, n = [], int(ok.sum())
    for r in rows:
        if r["split"] == OOD_SPLIT:
            if r["evidence_states"]:
                problems.append(f"{r['question_id']}: an ood question has no episode to hold evidence")
            continue
        key = (r["split"], r["episode_id"])
        asked.add(key)
        if key not in spans:
            problems.append(f"{r['question_id']}: its episode has no rows in episodes/{r['split']}")
            continue
        n += 1
        why = _problem(r, *index[key])
        if why:
            problems.append(f"{r['question_id']}: {why}")
    return problems, asked, n


def check_evidence(questions: pa.Table, episodes: pa.Table, report, workers: int | None = None) -> int:
    """Every question row's evidence against the episodes config, in chunks of rows on
    ``workers`` processes (None: one per core; the report is the same for any); the rows checked."""
    from qagen.plumbing.executor import map_items

    spans = _episode_spans(episodes, report)
    if not spans and episodes.num_rows:
        return 0
    cols = ["question_id", "split", "episode_id", "qtype", "answer", "objects", "high_idx", "evidence_states"]
    items = [(lo, min(lo + CHUNK, questions.num_rows)) for lo in range(0, questions.num_rows, CHUNK)]
    try:
        done = map_items(_check_chunk, items, workers=workers, desc="evidence", progress=False, chunksize=1,
                         unit="rows", count=lambda it: it[1] - it[0], initializer=_init,
                         initargs=({"spans": spans, "episodes": episodes.select(["high_idx", "seen_types"]),
                                    "arrays": EpisodeArrays.of(episodes, spans),
                                    "table": questions.select(cols)},))
    finally:
        _init({})  # an in-process run leaves nothing behind
    asked: set[tuple[str, str]] = set()
    n = 0
    for problems, eps, rows in done:
        for p in problems:
            report.add(p)
        asked |= eps
        n += rows
    for split, eid in sorted(set(spans) - asked)[:5]:
        report.add(f"episodes/{split}: episode {eid} has rows but no question")
    return n


__all__ = ["check_evidence", "read_episode_shards"]
