"""Which question rows' ``evidence_states`` surely are what their type's rule says, on arrays.

``validate`` reads each row's evidence against its episode's rows of the episodes config
(:mod:`qagen.release.episodes_check`). Read one row at a time, in Python, that was most of the
check's time, while nearly every row of a good release holds. Here a chunk's rows are *certified*
together, in numpy: a row is certified only where its rule surely holds. Every other row (a
problem, or a case these arrays leave open: an ood row, an episode whose rows come in two runs, a
type with no rule, a list that should be empty) is read as before, one at a time, which also words
its problem. The report is therefore that of the row-at-a-time check, row for row.

Each rule, as :data:`~qagen.plumbing.qtypes.EvidenceRule` words it, is tested as "every listed
state qualifies, and there are as many listed as qualify": with the list strictly ascending and
within the episode, that is equality with the rule's list."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from qagen.plumbing.qtypes import SPECS
from qagen.plumbing.schema import OOD_SPLIT
from qagen.plumbing.text import words_of_type

_SEP = "\x1f"  # between a split and an episode id in a key (neither holds it)
# The rules decided here, numbered; 0: left to the row-at-a-time check.
_DECIDED = ("", "seen", "named_step", "side_step", "two_steps", "seen_before_step", "seen_in_step",
          "every_state", "none")
_CODE = {r: i for i, r in enumerate(_DECIDED)}


def _keys(split: pa.ChunkedArray | pa.Array, eid: pa.ChunkedArray | pa.Array) -> pa.Array:
    a = pc.binary_join_element_wise(split, eid, _SEP)
    return a.combine_chunks() if isinstance(a, pa.ChunkedArray) else a


def _count(codes: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """How many of the sorted ``codes`` lie in [lo, hi)."""
    return np.searchsorted(codes, hi) - np.searchsorted(codes, lo)


def _member(codes: np.ndarray, q: np.ndarray) -> np.ndarray:
    at = np.minimum(np.searchsorted(codes, q), max(len(codes) - 1, 0))
    return codes[at] == q if len(codes) else np.zeros(len(q), bool)


@dataclass(frozen=True)
class EpisodeArrays:
    """The episodes config as sorted integer codes: per episode held in one run of rows (``keys``,
    split and id) its first row and number of states; each row's plan step; and, for every pair of
    a state and a type surely seen there, the codes (episode, type, state) and (episode, type, step)."""

    keys: pa.Array
    start: np.ndarray
    size: np.ndarray
    step: np.ndarray  # plan step of each row of the episodes table
    types: pa.Array  # the types seen, each type's code its place here
    n_steps: int  # above every plan step
    n_states: int  # above every state index
    steps: np.ndarray  # sorted codes episode * n_steps + step, one per state
    first: np.ndarray  # the state (row) each of ``steps`` codes comes from, in the same order
    seen: np.ndarray  # sorted codes (episode * T + type) * n_states + state
    seen_steps: np.ndarray  # sorted codes (episode * T + type) * n_steps + step

    @classmethod
    def of(cls, episodes: pa.Table, spans: dict[tuple[str, str], list[tuple[int, int]]]) -> EpisodeArrays:
        single = sorted((lo, hi, k) for k, runs in spans.items() if len(runs) == 1 for lo, hi in runs)
        start = np.array([lo for lo, _, _ in single], np.int64)
        size = np.array([hi - lo for lo, hi, _ in single], np.int64)
        keys = pa.array([s + _SEP + e for _, _, (s, e) in single], pa.string())
        step = episodes.column("high_idx").to_numpy().astype(np.int64)
        ep_of = np.full(episodes.num_rows, -1, np.int64)  # each row's episode (-1: not one held here)
        ep_of[np.repeat(start, size) + _within(size)] = np.repeat(np.arange(len(start)), size)
        n_steps = int(step.max()) + 1 if step.size else 1
        n_states = int(size.max()) + 1 if size.size else 1
        rows = np.flatnonzero(ep_of >= 0)
        order = np.argsort(ep_of[rows] * n_steps + step[rows], kind="stable")
        steps = (ep_of[rows] * n_steps + step[rows])[order]
        # every (row, type seen) pair as codes, a few arrays of one int per pair at a time (the
        # column itself stays in its chunks: 1.6M pairs on the nine's)
        seen_col = episodes.column("seen_types")
        flat = pc.list_flatten(seen_col)
        types = pc.unique(flat)
        codes = pc.index_in(flat, value_set=types).chunks
        t = np.concatenate([c.to_numpy(zero_copy_only=False) for c in codes] or [np.zeros(0, np.int32)])
        t = t.astype(np.int64)
        parent = np.concatenate([pc.list_parent_indices(c).to_numpy() + off for c, off in zip(
            seen_col.chunks, np.cumsum([0] + [len(c) for c in seen_col.chunks[:-1]]), strict=True)]
            or [np.zeros(0, np.int64)])
        n_types = len(types)
        mine = ep_of >= 0
        e_row = np.where(mine, ep_of, 0)
        # code (episode * T + type) * n_states + state = row part + type part
        seen = (np.where(mine, e_row * n_types * n_states - start[e_row] + np.arange(len(ep_of)), -1)
                if len(start) else np.full(len(ep_of), -1, np.int64))[parent]
        keep = seen >= 0  # pairs of episodes held here (all of them, but where an episode's rows recur)
        seen += t * n_states
        seen_steps = (e_row * n_types * n_steps + step)[parent]
        seen_steps += t * n_steps
        seen, seen_steps = (seen, seen_steps) if keep.all() else (seen[keep], seen_steps[keep])
        seen.sort()
        seen_steps.sort()
        return cls(keys, start, size, step, types, n_steps, n_states, steps, rows[order], seen, seen_steps)


def _within(size: np.ndarray) -> np.ndarray:
    """0..n-1 for each n of ``size``, one after another."""
    total = int(size.sum())
    return np.arange(total) - np.repeat(np.cumsum(size) - size, size)


def _type_codes(rows: pa.Table, rule: np.ndarray, ea: EpisodeArrays) -> np.ndarray:
    """Per row the code of the type its rule reads (-1: none): for ``seen`` the object the answer
    names (else the first), for the other rules the first object."""
    objects = rows.column("objects").combine_chunks()
    flat = pc.list_flatten(objects)
    parent = pc.list_parent_indices(objects).to_numpy()
    bounds = objects.offsets.to_numpy()
    offsets, has = bounds[:-1] - bounds[0], np.diff(bounds) > 0  # each row's first object in ``flat``
    uniq = pc.unique(flat)
    words = pa.array([words_of_type(o) for o in uniq.to_pylist()], pa.string())
    flat_words = words.take(pc.index_in(flat, value_set=uniq))
    answers = rows.column("answer").combine_chunks().take(pa.array(parent))
    hit = pc.fill_null(pc.equal(flat_words, answers), False).to_numpy(zero_copy_only=False)
    pick = np.where(has, offsets, 0)
    first_hit, at = np.unique(parent[hit], return_index=True)
    seen_rows = rule[first_hit] == _CODE["seen"]
    pick[first_hit[seen_rows]] = np.flatnonzero(hit)[at[seen_rows]]
    codes = pc.fill_null(pc.index_in(flat, value_set=ea.types), -1).to_numpy(zero_copy_only=False)
    out = np.where(has, codes[np.minimum(pick, max(len(codes) - 1, 0))] if len(codes) else -1, -1)
    return out.astype(np.int64)


def certified(rows: pa.Table, ea: EpisodeArrays) -> np.ndarray:
    """Per row (columns split, episode_id, qtype, answer, objects, high_idx, evidence_states)
    whether its evidence surely is what its type's rule says of its episode (see the module doc)."""
    n = rows.num_rows
    if not n:
        return np.zeros(0, bool)
    qtype = rows.column("qtype").combine_chunks()
    names = pc.unique(qtype)
    by_name = np.array([_CODE.get(SPECS[q].evidence or "", 0) if q in SPECS else 0
                        for q in names.to_pylist()] or [0], np.int64)
    rule = by_name[pc.index_in(qtype, value_set=names).to_numpy(zero_copy_only=False)]
    before = pc.ends_with(qtype, "before").to_numpy(zero_copy_only=False)
    e = pc.index_in(_keys(rows.column("split"), rows.column("episode_id")), value_set=ea.keys)
    e = pc.fill_null(e, -1).to_numpy(zero_copy_only=False).astype(np.int64)
    no = pc.fill_null(pc.equal(rows.column("answer"), "no"), False).to_numpy(zero_copy_only=False)
    h_col = rows.column("high_idx")
    has_h = pc.is_valid(h_col).to_numpy(zero_copy_only=False)
    h = pc.fill_null(h_col, -1).to_numpy(zero_copy_only=False).astype(np.int64)
    ev = rows.column("evidence_states").combine_chunks()
    length = np.diff(ev.offsets.to_numpy())
    k = pc.list_flatten(ev).to_numpy(zero_copy_only=False).astype(np.int64)
    parent = pc.list_parent_indices(ev).to_numpy()
    known = (e >= 0) & pc.not_equal(rows.column("split"), OOD_SPLIT).to_numpy(zero_copy_only=False)
    e_safe = np.where(known, e, 0)
    size = np.where(known, ea.size[e_safe] if len(ea.size) else 0, 0)
    # the list: ascending, within the episode (an element's row not known: not certified below)
    inside = (k >= 0) & (k < size[parent])
    rising = np.ones(len(k), bool)
    rising[1:] = (k[1:] > k[:-1]) | (parent[1:] != parent[:-1])
    ok = known & (np.bincount(parent, weights=~(inside & rising), minlength=n) == 0)
    g = np.where(inside, (ea.start[e_safe] if len(ea.start) else 0)[parent] + k, 0)
    st = ea.step[g] if len(ea.step) else np.zeros(len(k), np.int64)
    t = _type_codes(rows, rule, ea)
    holds = _holds(rule, before, e_safe, h, has_h, t, k, st, parent, length, ea)
    return ok & np.where(no, length == 0, holds)


def _holds(rule, before, e, h, has_h, t, k, st, parent, length, ea: EpisodeArrays) -> np.ndarray:
    """Per row whether its (ascending, in-range) list is its rule's, by rule number (0: never)."""
    n, H, S = len(rule), ea.n_steps, ea.n_states
    h_ok = has_h & (h >= 0) & (h < H)
    hq = np.clip(h, 0, H - 1)

    def step_count(step: np.ndarray) -> np.ndarray:
        return _count(ea.steps, e * H + step, e * H + step + 1)

    def all_(el: np.ndarray) -> np.ndarray:  # every element of the row's list
        return np.bincount(parent, weights=~el, minlength=n) == 0

    T = len(ea.types)
    tq = np.maximum(t, 0)
    base = (e * T + tq) * S
    seen_el = _member(ea.seen, base[parent] + k) & (t[parent] >= 0)
    seen_n = np.where(t >= 0, _count(ea.seen, base, base + S), 0)
    lo = np.full(n, H, np.int64)  # lowest and highest step of the row's states
    hi = np.full(n, -1, np.int64)
    np.minimum.at(lo, parent, st)
    np.maximum.at(hi, parent, st)
    lo_q, hi_q = np.clip(lo, 0, H - 1), np.clip(hi, 0, H - 1)
    # the first state of the named step (the states before the step lie below it), 0 where it has none
    at = np.searchsorted(ea.steps, e * H + hq)
    found = h_ok & (step_count(hq) > 0)
    k0 = np.where(found, ea.first[np.minimum(at, max(len(ea.first) - 1, 0))] - ea.start[e], 0) if len(
        ea.first) else np.zeros(n, np.int64)
    ss = (e * T + tq) * H + hq
    tests = {
        "seen": (t >= 0) & all_(seen_el) & (length == seen_n),
        "named_step": h_ok & all_(st == h[parent]) & (length == step_count(hq)),
        "side_step": (length > 0) & all_(st == lo[parent]) & (lo != h) & ((lo < h) == before)
                     & (length == step_count(lo_q)) & h_ok,
        "two_steps": (length > 0) & (lo != hi) & all_((st == lo[parent]) | (st == hi[parent]))
                     & (length == step_count(lo_q) + step_count(hi_q)),
        "seen_before_step": has_h & (t >= 0) & all_(seen_el & (k < k0[parent]))
                            & (length == np.where(t >= 0, _count(ea.seen, base, base + k0), 0)),
        "seen_in_step": h_ok & (t >= 0) & all_(seen_el & (st == h[parent]))
                        & (length == np.where(t >= 0, _count(ea.seen_steps, ss, ss + 1), 0)),
        "every_state": length == ea.size[e] if len(ea.size) else np.zeros(n, bool),
        "none": length == 0,
    }
    out = np.zeros(n, bool)
    for name, holds in tests.items():
        mine = rule == _CODE[name]
        out[mine] = holds[mine]
    return out


__all__ = ["EpisodeArrays", "certified"]
