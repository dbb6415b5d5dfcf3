"""Why episodes were quarantined, for the console: a count per reason and the first few with
where each came from (``<file>:<line>`` for a plain source, the archive member for ALFRED).

The reasons are the scenes table's (``ingest: <field>: <what>`` or ``replay: <what>``); where an
episode came from is the ``source`` column ingest wrote, so this works for any episode source.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from pathlib import Path

from qagen.plumbing.fileio import read_parquet
from qagen.sources.replay_tables import episodes_path, scenes_path

FIRST = 3  # how many quarantined episodes are named one by one


def quarantined(out: str | Path, split: str) -> list[tuple[str, str]]:
    """(where, reason) of each quarantined episode of a replayed split, in the scenes table's order."""
    scenes = read_parquet(scenes_path(out, split), columns=["episode_id", "task_path", "status", "reason"])
    bad = [r for r in scenes.to_pylist() if r["status"] != "ok"]
    if not bad:
        return []
    where: dict[tuple[str, str], list[str]] = defaultdict(list)
    ingested = read_parquet(episodes_path(out, split), columns=["episode_id", "task_path", "source"])
    for r in ingested.to_pylist():
        where[(r["episode_id"], r["task_path"])].append(r["source"])
    out_rows = []
    for r in bad:
        # one episode id and task path can be ingested twice (a duplicate): take them in turn
        sources = where.get((r["episode_id"], r["task_path"])) or [r["task_path"]]
        src = sources.pop(0) if len(sources) > 1 else sources[0]
        out_rows.append((src, r["reason"] or "no reason given"))
    return out_rows


def reason_kind(reason: str) -> str:
    """What a reason counts under: its stage and field (``ingest: task_type``), without the value
    at fault, so that lines broken the same way count together."""
    parts = [p.strip() for p in reason.split(": ")]
    return ": ".join(parts[:2]) if len(parts) > 2 else reason


def summary(items: list[tuple[str, str]], first: int = FIRST, rest_in: str = "") -> list[str]:
    """The console lines of a split's quarantine: ``N × <reason>`` per reason (most first), then
    the first ``first`` as ``<where>: <reason>`` (and where the rest are: ``rest_in``)."""
    if not items:
        return []
    counts = Counter(reason_kind(r) for _, r in items)
    lines = [f"{n} × {kind}" for kind, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))]
    lines += [f"{w}: {r}" for w, r in items[:first]]
    if len(items) > first:
        lines.append(f"… and {len(items) - first} more" + (f" ({rest_in})" if rest_in else ""))
    return lines


__all__ = ["quarantined", "reason_kind", "summary"]
