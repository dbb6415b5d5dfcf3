"""What the manifest says of a split's rows: counts per qtype, yes/no balance, either/or
option position, and per qtype how many episodes asked nothing and why."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from .qtypes import answers_of


def split_summary(table: pa.Table, qtypes: Iterable[str]) -> dict[str, Any]:
    """Episodes, rows, counts per qtype (every one of ``qtypes``, zero or not) and balance of
    one split's rows (grouped in Arrow)."""
    groups = []
    if table.num_rows:
        # Is the answer the first choice? (False without choices.) The first choices of the rows
        # that have some, scattered back: if_else over the list column took 0.3 s a train split.
        ch, answer = table.column("choices"), table.column("answer")
        has = pc.fill_null(pc.greater(pc.list_value_length(ch), 0), False)
        heads = pc.list_element(ch.filter(has), 0)
        first = np.zeros(table.num_rows, bool)
        is_first = pc.fill_null(pc.equal(heads, answer.filter(has)), False)
        first[np.flatnonzero(has.to_numpy())] = is_first.to_numpy()
        t = pa.table({"qtype": table.column("qtype"), "answer": answer, "first": first})
        by = t.group_by(["qtype", "answer", "first"]).aggregate([([], "count_all")]).to_pylist()
        groups = [(r["qtype"], r["answer"], r["first"], r["count_all"]) for r in by]
    ep = table.column("episode_id")
    episodes = pc.count_distinct(pc.filter(ep, pc.not_equal(ep, ""))).as_py()
    counts = {q: 0 for q in qtypes}
    balance: dict[str, dict[str, int]] = {}
    for q, a, first, n in sorted(groups, key=lambda g: (g[0], g[1], g[2])):
        counts[q] = counts.get(q, 0) + n
        kind = answers_of(q)
        if kind == "yes_no":
            b = balance.setdefault(q, {"yes": 0, "no": 0})
            b[a] = b.get(a, 0) + n
        elif kind == "either_or":
            b = balance.setdefault(q, {"first": 0, "second": 0})
            b["first" if first else "second"] += n
    return {"episodes": episodes, "rows": table.num_rows, "counts": counts,
            "balance": dict(sorted(balance.items()))}


def skip_counts(skipped: Iterable[Mapping[str, str]]) -> dict[str, dict[str, int]]:
    """qtype → reason → episodes, from each episode's ``{qtype: reason}`` (sorted, for stable bytes)."""
    c = Counter((q, why) for s in skipped for q, why in s.items())
    out: dict[str, dict[str, int]] = {}
    for (q, why), n in sorted(c.items()):
        out.setdefault(q, {})[why] = n
    return out


__all__ = ["skip_counts", "split_summary"]
