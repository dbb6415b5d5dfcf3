"""Re-derive every answer of a release from its episodes and replay tables.

Used by ``qagen validate --source/--replay`` (or ``--alfred``). It shares the *facts* of an episode with the
generator (plan steps in simple English, what the low-level actions did, the cleaned human
sentences: :func:`qagen.corpus.questions.episode_facts`) and its rules for negatives, but none of
its sampling: each row is checked on its own by its qtype's check in
:data:`qagen.corpus.qtypes.TABLE`.

The episodes are loaded and their rows checked a chunk at a time, in one pass over the split. A
check that reads the whole split (a complex negative's sentence must come from another episode of
the split and room type) cannot finish in its chunk: its row goes back to the parent with what the
check reads of its episode (:class:`LaterFacts`) and is checked there once every chunk's sentences
are in.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Collection, Iterator
from contextvars import ContextVar
from pathlib import Path
from typing import Any, NamedTuple

import pyarrow as pa
import pyarrow.compute as pc

from qagen.corpus.load import SplitEpisodes, SplitTables
from qagen.corpus.priors import Priors
from qagen.corpus.qtypes import TABLE, register, registered
from qagen.corpus.questions import CheckContext, type_phrase
from qagen.corpus.questions.base import EvidenceContext, qa_of_row
from qagen.corpus.visibility import EpisodeStates
from qagen.plumbing.executor import iter_items
from qagen.plumbing.fileio import decoded
from qagen.plumbing.schema import OOD_SPLIT
from qagen.sources.ingest import ingest
from qagen.sources.registry import open_source

from .sentences import chunk_sentences as _sentences
from .sentences import merge_sentences, split_sentences

COLUMNS = ["split", "episode_id", "task_path", "question_id", "qtype", "question", "answer", "choices",
           "objects", "high_idx", "annotation_idx"]
_REPEATED = {"split", "episode_id", "task_path", "qtype", "question", "answer"}


def _with_details(split: str, table: pa.Table) -> bool:
    """Whether one of the split's rows is of an extended type (whose checks read the per-state
    replay record, :class:`~qagen.corpus.extended.detail.EpisodeDetail`)."""
    from qagen.corpus.extended import NAMES

    mine = pc.equal(table.column("split"), split)
    return pc.any(pc.and_(mine, pc.is_in(table.column("qtype"), pa.array(sorted(NAMES))))).as_py()


# What one validate run has loaded, per replay folder and split: the release's configs re-derive
# from the same replay, and loading a split is most of a config's check.
_LOADED: ContextVar[dict | None] = ContextVar("qagen_rederive_loaded", default=None)


@contextlib.contextmanager
def shared_loads() -> Iterator[None]:
    """Within the block, a split loaded once for every re-derivation (the outermost block owns it)."""
    token = _LOADED.set({}) if _LOADED.get() is None else None
    try:
        yield
    finally:
        if token is not None:
            _LOADED.reset(token)


def _loaded(key: tuple, load: Callable[[], Any]) -> Any:
    cache = _LOADED.get()
    if cache is None:
        return load()
    if key not in cache:
        cache[key] = load()
    return cache[key]


def check_row(r: dict[str, Any], c: CheckContext, known: Collection[str] | None = None) -> str | None:
    """What is wrong with one row's answer, or None. ``known``: the names of the types its release
    folder knows (None: every type known here)."""
    qt = TABLE.get(r["qtype"]) if known is None or r["qtype"] in known else None
    return qt.check(r, c) if qt is not None else f"unknown qtype {r['qtype']}"


def check_evidence(r: dict[str, Any], facts, states: EpisodeStates) -> str | None:
    """What is wrong with a row's ``evidence_states`` against the episode's replay states: each
    must be a state of the episode, a "yes" object surely seen in each, an action's in the step
    it names, and the list every such state in order (its qtype's evidence rule)."""
    got = r["evidence_states"]
    n = len(states.high_idx)
    if got and (min(got) < 0 or max(got) >= n):
        return f"evidence_states {got[:5]}: not states of the episode (it has {n})"
    qt = TABLE[r["qtype"]]
    if qt.category == "object" and r["answer"] != "no":
        t = next((o for o in r["objects"] if type_phrase(o) == r["answer"]), r["objects"][0])
        seen = set(states.seen_at.get(t, ()))
        unseen = [k for k in got if k not in seen]
        if unseen:
            return f"evidence state {unseen[0]}: {t} is not surely seen there"
    if qt.category == "action" and r["answer"] != "no":
        off = [k for k in got if states.high_idx[k] != r["high_idx"]]
        if off:
            return f"evidence state {off[0]}: not in plan step {r['high_idx']}"
    want = list(qt.evidence_states(qa_of_row(r), EvidenceContext(facts, states)))
    if got != want:
        return f"evidence_states {got[:8]} should be {want[:8]}" + (" (a sure absence)" if not want else "")
    return None


_work: dict[str, Any] = {}  # in a worker: the rows, each split's tables and sentences (set by _init)
CHUNK = 256  # episodes per task, as the build's


def _init(work: dict[str, Any]) -> None:
    global _work
    _work = work
    for qt in work.get("qtypes", ()):  # known to a worker that did not fork from the parent (Ray's)
        if qt.name not in TABLE:
            register(qt)


class _Later(Exception):
    """A check read the split's sentences, which no chunk holds whole: its row is checked again in
    the parent once every chunk's sentences are in (:func:`rederive`)."""


class _SentencesLater:
    """The split's sentences as a chunk's checks see them: reading them defers the row."""

    def get(self, *_: Any) -> Any:
        raise _Later

    __getitem__ = __contains__ = get


class LaterFacts(NamedTuple):
    """What a check that reads the split's sentences may read of its episode, sent to the parent
    with the row (the episode's :class:`~qagen.corpus.questions.EpisodeFacts` stay in the worker)."""

    episode_id: str
    sentences: frozenset[str]
    done: frozenset[str]


def scan_chunk(item: tuple[str, int, int]) -> tuple[list[str], list[dict[str, str]], dict]:
    """A chunk's usable episodes (ids), its excluded ones and its sentences
    (:func:`split_sentences` of its episodes)."""
    split, lo, hi = item
    se = _work["tables"][split].chunk(lo, hi).load(states=False)
    return [u.episode.episode_id for u in se.usable], se.excluded, _sentences(se)


def check_chunk(item: tuple[str, int, int]) -> dict[str, Any]:
    """A chunk's episodes loaded once and each plan's rows of them checked (``plans``: per plan
    :func:`_check_rows`, None where it has no row of the split), with the chunk's usable episodes
    (``usable``, ids), excluded ones (``excluded``) and, where a plan's row reads them, its
    sentences (``sentences``, :func:`split_sentences` of its episodes; else None)."""
    from qagen.corpus.extended.detail import details_of

    split, lo, hi = item
    chunk = _work["tables"][split].chunk(lo, hi)
    se = chunk.load()
    usable = {u.episode.episode_id: u for u in se.usable}
    plans = [(w, w["splits"].get(split)) for w in _work["plans"]]
    details = (details_of(chunk.states, chunk.scenes, chunk.replay)
               if any(sp is not None and sp["details"] for _, sp in plans) else None)
    ids = chunk.episodes.column("episode_id").combine_chunks()
    out = [None if sp is None else _check_rows(w, sp, ids, se, usable, details if sp["details"] else None)
           for w, sp in plans]
    later = any(d is not None and d["later"] for d in out)
    return {"plans": out, "usable": list(usable), "excluded": se.excluded,
            "sentences": _sentences(se) if later else None}


def _check_rows(w: dict[str, Any], sp: dict[str, Any], ids: pa.Array, se: SplitEpisodes,
                usable: dict, details: dict | None) -> dict[str, Any]:
    """One plan's rows of a chunk's episodes checked: the problems, each with the row's position
    among the split's rows (``problems``), the episodes asked (``asked``), how many rows (``rows``)
    and the rows whose checks read the split's sentences (``later``: position, row, room type,
    :class:`LaterFacts`, the evidence's problem or None)."""
    at = pc.indices_nonzero(pc.is_in(sp["episode_id"], value_set=ids))  # positions among the split's rows
    rows = decoded(w["table"].take(sp["rows"].take(at))).to_pylist()  # plain before Python
    problems, later, with_rows, priors, pending = [], [], set(), w["priors"], _SentencesLater()
    facts_later: dict[str, LaterFacts] = {}
    for pos, r in zip(at.to_pylist(), rows, strict=True):
        u = usable.get(r["episode_id"])
        if u is None:
            problems.append((pos, f"{r['question_id']}: episode not usable in the sources"))
            continue
        with_rows.add(r["episode_id"])
        if r["task_path"] != u.episode.task_path:
            problems.append((pos, f"{r['question_id']}: task_path differs from the episode's"))
        room = u.visibility.room
        c = CheckContext(u.facts, u.visibility, priors.room(room), pending,
                         details.get(r["episode_id"]) if details is not None else None)
        try:
            why = check_row(r, c, w["qtypes"])
        except _Later:
            f = u.facts
            if f.episode_id not in facts_later:  # one per episode (``sentences`` is made anew each call)
                facts_later[f.episode_id] = LaterFacts(f.episode_id, f.sentences, f.done)
            ev = check_evidence(r, f, se.states[r["episode_id"]]) if w["with_evidence"] else None
            later.append((pos, r, room, facts_later[f.episode_id], ev))
            continue
        if why is None and w["with_evidence"]:
            why = check_evidence(r, u.facts, se.states[r["episode_id"]])
        if why:
            problems.append((pos, f"{r['question_id']}: {why}"))
    return {"problems": problems, "asked": with_rows, "rows": len(rows), "later": later}


def _checked_later(later: list, sentences: dict,
                   known: Collection[str] | None = None) -> list[tuple[int, str]]:
    """The problems of the rows a chunk deferred, checked with the split's ``sentences``."""
    out = []
    for pos, r, room, facts, ev in later:
        why = check_row(r, CheckContext(facts, None, None, sentences.get(room, {})), known) or ev
        if why:
            out.append((pos, f"{r['question_id']}: {why}"))
    return out


# What the checks read of the states and the scenes: loading an episode, and its detail.
def _columns() -> tuple[list[str], list[str]]:
    from qagen.corpus.extended.detail import DETAIL_SCENE_COLUMNS, DETAIL_STATE_COLUMNS
    from qagen.corpus.load import LOAD_STATE_COLUMNS
    from qagen.corpus.visibility import SCENE_COLUMNS

    return (list(dict.fromkeys([*LOAD_STATE_COLUMNS, *DETAIL_STATE_COLUMNS])),
            list(dict.fromkeys([*SCENE_COLUMNS, *DETAIL_SCENE_COLUMNS])))


def _split(replay: Path, split: str) -> dict[str, Any]:
    """A split's tables and its chunks, read once per validate run (``shared_loads``)."""

    def read() -> dict[str, Any]:
        states, scenes = _columns()
        tables = SplitTables.read(replay, split, state_columns=states, scene_columns=scenes)
        items = [(split, lo, min(lo + CHUNK, len(tables))) for lo in range(0, len(tables), CHUNK)]
        return {"tables": tables, "items": items}

    return _loaded(("split", replay, split), read)


def _sentences_of(split: str, items: list, done: list[dict], tables: SplitTables, executor: str,
                  workers: int | None) -> dict:
    """The split's sentences: its chunks' as their checks sent them, the others' from a scan."""
    missing = [it for it, d in zip(items, done, strict=True) if d["sentences"] is None]
    scanned = iter(_map(scan_chunk, missing, {"tables": {split: tables}}, executor, workers))
    out: dict = {}
    for d in done:
        merge_sentences(out, d["sentences"] if d["sentences"] is not None else next(scanned)[2])
    return out


def _map(fn, items, work, executor, workers):
    try:
        yield from iter_items(fn, items, workers=workers, executor=executor, desc="re-derive", progress=False,
                              chunksize=1, count=lambda it: it[2] - it[1], initializer=_init,
                              initargs=(work | {"qtypes": tuple(TABLE.values())},))
    finally:
        _init({})  # an in-process run leaves nothing behind


class Plan(NamedTuple):
    """One release folder's re-derivation, ready to run with others (:func:`run_rederive`)."""

    report: Any
    replay: Path
    manifest: dict
    work: dict[str, Any]  # what the workers read of it (check_chunk)
    qtypes: tuple  # the folder's known types (QType records)


def rederive(table: pa.Table, manifest: dict, report, *, alfred: Any = None,
             replay: str | Path | None = None, priors: Priors | None = None, workers: int | None = None,
             executor: str = "local") -> None:
    """Check every row of ``table`` against its episode (:func:`plan_rederive`, :func:`run_rederive`):
    the episodes loaded and their rows checked a chunk at a time on the executor's ``workers`` (no
    process holds a split as Python objects), the report the same for any number and chunking."""
    with shared_loads():
        run_rederive([plan_rederive(table, manifest, report, alfred=alfred, replay=replay, priors=priors)],
                     workers, executor)


def plan_rederive(table: pa.Table, manifest: dict, report, *, alfred: Any = None,
                  replay: str | Path | None = None, priors: Priors | None = None) -> Plan | None:
    """:func:`rederive`'s checks of ``table`` made ready, or None (and why, in ``report``) where
    they cannot run. ``priors``: the release's ``priors.json`` (per room type, the object types
    negatives may come from). ``alfred``: the episode source the release was built from
    (``qagen.sources.registry.open_source``), ingested again first; None: the replay folder's
    episodes as they are."""
    if replay is None:
        report.add("re-deriving answers needs --replay (the replay folder the release was built from)")
        return None
    if priors is None:
        report.add("re-deriving answers needs the release's priors")
        return None
    replay = Path(replay)
    splits = sorted(set(table.column("split").to_pylist()) - {OOD_SPLIT})
    if alfred is not None:
        src = open_source(alfred)
        ingest(src, splits, replay, progress=False)
        sums = src.checksums(splits)
        for k, v in manifest["inputs"]["alfred"].items():
            if k in sums and sums[k] != v:
                report.add(f"{src.name} input {k} differs from the one the release was built from")
    with_evidence = "evidence_states" in table.column_names
    # the rows wait, in this process and in every worker, while the other folders are checked:
    # their repeated strings dictionary-encoded (train's 153 MiB of rows → 78)
    rows = table.select(COLUMNS + (["evidence_states"] if with_evidence else []))
    rows = pa.table({c: pc.dictionary_encode(rows.column(c)) if c in _REPEATED else rows.column(c)
                     for c in rows.column_names})
    work: dict[str, Any] = {"table": rows, "priors": priors, "with_evidence": with_evidence, "splits": {},
                            "qtypes": frozenset(TABLE)}
    for split in splits:
        rows = pc.indices_nonzero(pc.equal(table.column("split"), split))
        work["splits"][split] = {"rows": rows, "episode_id": table.column("episode_id").take(rows),
                                 "details": _with_details(split, table)}
    return Plan(report, replay, manifest, work, tuple(TABLE.values()))


def run_rederive(plans: list[Plan | None], workers: int | None = None, executor: str = "local") -> None:
    """Run the plans: those of one replay folder in one pass over its chunks, each chunk's
    episodes loaded once for all of them; each plan's problems added to its report, in its rows'
    order, the plans in turn."""
    plans = [p for p in plans if p is not None]
    for replay in dict.fromkeys(p.replay for p in plans):
        mine = [p for p in plans if p.replay == replay]
        splits = sorted({s for p in mine for s in p.work["splits"]})
        loaded = {s: _split(replay, s) for s in splits}
        items = [it for s in splits for it in loaded[s]["items"]]
        work = {"plans": [p.work for p in mine], "tables": {s: ld["tables"] for s, ld in loaded.items()}}
        known = {q.name: q for p in mine for q in p.qtypes}
        with registered(*(q for n, q in known.items() if n not in TABLE)):
            pa.default_memory_pool().release_unused()  # what the reads left: the workers fork now
            done = list(_map(check_chunk, items, work, executor, workers))
            for i, p in enumerate(mine):
                _finish(p, i, items, done, loaded, executor, workers)


def _finish(plan: Plan, i: int, items: list, done: list[dict], loaded: dict, executor: str,
            workers: int | None) -> None:
    """Plan ``i``'s problems from the chunks' results, added to its report."""
    report, table, n = plan.report, plan.work["table"], 0
    excluded = {(e["split"], e["task_path"]) for e in plan.manifest["excluded"]}
    for split, sp in plan.work["splits"].items():
        ld = loaded[split]
        chunks = [d for (s, _, _), d in zip(items, done, strict=True) if s == split]
        mine = [d["plans"][i] for d in chunks]
        usable = [e for d in chunks for e in d["usable"]]
        unusable = {(e["split"], e["task_path"]) for d in chunks for e in d["excluded"]}
        for miss in sorted(unusable - excluded)[:5]:
            report.add(f"{split}: {miss[1]} is unusable but the manifest does not list it")
        problems = [p for d in mine for p in d["problems"]]
        if any(d["later"] for d in mine):
            if "sentences" not in ld:  # the split's, whichever plan reads them first
                ld["sentences"] = _sentences_of(split, ld["items"], chunks, ld["tables"], executor, workers)
            sentences = ld["sentences"]
            problems += [p for d in mine for p in _checked_later(d["later"], sentences, plan.work["qtypes"])]
        with_rows = set().union(*(d["asked"] for d in mine))
        if sum(d["rows"] for d in mine) < len(sp["rows"]):  # rows of episodes the sources do not have at all
            known = pa.array(ld["tables"].episodes.column("episode_id").to_pylist(), pa.string())
            at = pc.indices_nonzero(pc.invert(pc.is_in(sp["episode_id"], value_set=known)))
            qids = table.column("question_id").take(sp["rows"].take(at)).to_pylist()
            problems += [(p, f"{q}: episode not usable in the sources") for p, q in zip(at.to_pylist(), qids,
                                                                                       strict=True)]
        for _, p in sorted(problems, key=lambda x: x[0]):  # in the rows' order
            report.add(p)
        n += len(sp["rows"])
        # the extended config asks only where the evidence makes an answer sure: not every episode
        for eid in sorted(set(usable) - with_rows)[:5] if plan.manifest.get("config") is None else ():
            report.add(f"{split}: usable episode {eid} has no questions and is not listed as excluded")
    report.checked["rederived_rows"] = n


__all__ = ["Plan", "check_chunk", "check_evidence", "check_row", "merge_sentences", "plan_rederive",
           "rederive", "run_rederive", "scan_chunk",
           "shared_loads", "split_sentences"]
