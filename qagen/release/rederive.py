"""Re-derive every answer of a release from its episodes and replay tables.

Used by ``qagen validate --source/--replay`` (or ``--alfred``). It shares the *facts* of an episode with the
generator (plan steps in simple English, what the low-level actions did, the cleaned human
sentences: :func:`qagen.corpus.questions.episode_facts`) and its rules for negatives, but none of
its sampling: each row is checked on its own by its qtype's check in
:data:`qagen.corpus.qtypes.TABLE`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from contextvars import ContextVar
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc

from qagen.corpus.load import SplitEpisodes, load_split
from qagen.corpus.priors import Priors
from qagen.corpus.qtypes import TABLE, register
from qagen.corpus.questions import CheckContext, type_phrase
from qagen.corpus.questions.actions import names_step
from qagen.corpus.questions.base import EvidenceContext, qa_of_row
from qagen.corpus.visibility import EpisodeStates
from qagen.plumbing.executor import map_items
from qagen.plumbing.schema import OOD_SPLIT
from qagen.sources.ingest import ingest
from qagen.sources.registry import open_source

COLUMNS = ["split", "episode_id", "task_path", "question_id", "qtype", "question", "answer", "choices",
           "objects", "high_idx", "annotation_idx"]


def split_sentences(se: SplitEpisodes) -> dict[int, dict[str, tuple[set[str], set[str]]]]:
    """room type → sentence → (episode ids that wrote it, step texts it describes), over a
    split's usable episodes, of the sentences that name their step's object (the sentences
    :func:`qagen.corpus.questions.actions.room_pools` draws complex negatives from)."""
    out: dict[int, dict[str, tuple[set[str], set[str]]]] = {}
    for u in se.usable:
        f = u.facts
        room = out.setdefault(u.visibility.room, {})
        for sents in f.aligned.values():
            for step, s in zip(f.steps, sents, strict=True):
                if not names_step(s, step):
                    continue
                e, t = room.setdefault(s, (set(), set()))
                e.add(f.episode_id)
                t.add(step.text)
    return out


def _details(replay: Path, split: str, table: pa.Table):
    """The split's per-state replay record where one of its rows is of an extended type (whose
    checks read it), else None."""
    from qagen.corpus.extended import NAMES
    from qagen.corpus.extended.detail import load_details

    mine = pc.equal(table.column("split"), split)
    if not pc.any(pc.and_(mine, pc.is_in(table.column("qtype"), pa.array(sorted(NAMES))))).as_py():
        return None
    return _loaded(("details", replay, split), lambda: load_details(replay, split))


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


def check_row(r: dict[str, Any], c: CheckContext) -> str | None:
    """What is wrong with one row's answer, or None."""
    qt = TABLE.get(r["qtype"])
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


_work: dict[str, Any] = {}  # in a worker: the table and each split's loaded episodes (set by _init)
CHUNK = 16384  # rows per task: ~40 tasks for the full nine types, enough to balance two workers


def _init(work: dict[str, Any]) -> None:
    global _work
    _work = work
    for qt in work.get("qtypes", ()):  # known to a worker that did not fork from the parent (Ray's)
        if qt.name not in TABLE:
            register(qt)


def check_chunk(item: tuple[str, int, int]) -> tuple[list[str], set[str], int]:
    """The problems of the split's rows ``lo:hi`` (in row order), the episodes they ask of and
    how many rows there were."""
    split, lo, hi = item
    w, sp = _work, _work["splits"][split]
    usable, details, priors = sp["usable"], sp["details"], w["priors"]
    rows = w["table"].take(sp["rows"][lo:hi]).to_pylist()
    problems, with_rows = [], set()
    for r in rows:
        u = usable.get(r["episode_id"])
        if u is None:
            problems.append(f"{r['question_id']}: episode not usable in the sources")
            continue
        with_rows.add(r["episode_id"])
        if r["task_path"] != u.episode.task_path:
            problems.append(f"{r['question_id']}: task_path differs from the episode's")
        room = u.visibility.room
        c = CheckContext(u.facts, u.visibility, priors.room(room), sp["sentences"].get(room, {}),
                         details.get(r["episode_id"]) if details is not None else None)
        why = check_row(r, c)
        if why is None and w["with_evidence"]:
            why = check_evidence(r, u.facts, sp["states"][r["episode_id"]])
        if why:
            problems.append(f"{r['question_id']}: {why}")
    return problems, with_rows, len(rows)


def rederive(table: pa.Table, manifest: dict, report, *, alfred: Any = None,
             replay: str | Path | None = None, priors: Priors | None = None, workers: int | None = None,
             executor: str = "local") -> None:
    """Check every row of ``table`` against its episode. ``priors``: the release's
    ``priors.json`` (per room type, the object types negatives may come from). ``alfred``: the
    episode source the release was built from (``qagen.sources.registry.open_source``), to
    ingest again first; None: the replay folder's episodes as they are. The rows are checked in
    chunks on the executor's ``workers``; the report is the same for any number of them."""
    if replay is None:
        report.add("re-deriving answers needs --replay (the replay folder the release was built from)")
        return
    if priors is None:
        report.add("re-deriving answers needs the release's priors")
        return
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
    excluded = {(e["split"], e["task_path"]) for e in manifest["excluded"]}
    work: dict[str, Any] = {"table": table.select(COLUMNS + (["evidence_states"] if with_evidence else [])),
                            "priors": priors, "with_evidence": with_evidence, "splits": {},
                            "qtypes": tuple(TABLE.values())}
    items = []
    for split in splits:
        se = _loaded(("split", replay, split), lambda split=split: load_split(replay, split))
        rows = pc.indices_nonzero(pc.equal(table.column("split"), split))
        work["splits"][split] = {
            "usable": {u.episode.episode_id: u for u in se.usable}, "states": se.states, "rows": rows,
            "sentences": _loaded(("sentences", replay, split), lambda se=se: split_sentences(se)),
            "details": _details(replay, split, table), "se": se}
        items += [(split, lo, min(lo + CHUNK, len(rows))) for lo in range(0, len(rows), CHUNK)]
    try:
        done = map_items(check_chunk, items, workers=workers, executor=executor, desc="re-derive",
                         progress=False, chunksize=1, count=lambda it: it[2] - it[1], unit="rows",
                         initializer=_init, initargs=(work,))
    finally:
        _init({})  # an in-process run leaves nothing behind
    n = 0
    for split in splits:
        sp = work["splits"][split]
        for miss in sorted({(e["split"], e["task_path"]) for e in sp["se"].excluded} - excluded)[:5]:
            report.add(f"{split}: {miss[1]} is unusable but the manifest does not list it")
        with_rows = set()
        for (s, _, _), (problems, eps, rows) in zip(items, done, strict=True):
            if s == split:
                for p in problems:
                    report.add(p)
                with_rows |= eps
                n += rows
        # the extended config asks only where the evidence makes an answer sure: not every episode
        for eid in sorted(set(sp["usable"]) - with_rows)[:5] if manifest.get("config") is None else ():
            report.add(f"{split}: usable episode {eid} has no questions and is not listed as excluded")
    report.checked["rederived_rows"] = n


__all__ = ["check_chunk", "check_evidence", "check_row", "rederive", "shared_loads", "split_sentences"]
