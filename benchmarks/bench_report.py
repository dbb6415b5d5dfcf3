"""``make bench``'s arithmetic and its Markdown: pure functions of the measured runs, so that
tests/benchmarks/ can check every number of the report on fixed inputs.

A *run* is one stage's timing in one round; a *column* is one checkout's runs by stage (``before``:
the ``--baseline`` ref, ``after``: this checkout; or this checkout alone). Every multiple is of
the same round's floor, taken per round and then its median, so a round on a slow minute does not
mix with another's floor.
"""

from __future__ import annotations

import statistics
from typing import NamedTuple

MIB_LIMIT = 1024  # every stage's peak RSS target: 1 GiB


class Run(NamedTuple):
    """One timed stage: wall and CPU seconds (its worker processes included), the largest single
    process's peak RSS in MiB, and the exit code (the first non-zero one of its commands)."""

    wall: float
    cpu: float
    rss: float
    code: int


class Summary(NamedTuple):
    wall: float  # median over the rounds
    cpu: float  # median
    rss: float  # the largest
    code: int  # the worst (largest in magnitude)
    walls: tuple[float, ...]  # each round's, in round order


# The pipeline multiples the report checks: a label, the stages summed per round, the target (× floor).
PATHS = (
    ("whole path (replay + build + build --config extended + validate --alfred --replay)",
     ("replay geometry", "build", "build --config extended", "validate --alfred --replay"), 8.0),
    ("replay + build of the nine", ("replay geometry", "build"), 4.0),
    ("ingest + replay + build", ("ingest (archives → episodes)", "replay geometry", "build"), None),
)


def summarise(runs: list[Run]) -> Summary:
    return Summary(
        wall=statistics.median(r.wall for r in runs),
        cpu=statistics.median(r.cpu for r in runs),
        rss=max(r.rss for r in runs),
        code=max((r.code for r in runs), key=abs),
        walls=tuple(r.wall for r in runs),
    )


def round_multiples(column: dict[str, list[Run]], floor: list[Run], stages) -> list[float]:
    """Per round, the stages' wall seconds summed over that round's floor."""
    return [sum(column[s][r].wall for s in stages) / floor[r].wall for r in range(len(floor))]


def verdict(value: float, target: float | None) -> str:
    if target is None:
        return "no target"
    return f"target ≤ {target:g}×: {'met' if value <= target else 'missed'}"


def status(code: int, tolerated: dict[int, str]) -> str:
    """A stage's status word: "ok", a tolerated exit's meaning, or "exit N"."""
    if code == 0:
        return "ok"
    return tolerated.get(code, f"exit {code}")


def failed(columns: dict[str, dict[str, list[Run]]], tolerated: dict[str, dict[int, str]]) -> list[str]:
    """Each "column: stage" with a run whose exit code is neither 0 nor tolerated for that stage."""
    return [f"{c}: {s}" for c, col in columns.items() for s, runs in col.items()
            if any(r.code != 0 and r.code not in tolerated.get(s, {}) for r in runs)]


def _cell(values: list[str], once: bool = False) -> str:
    """One cell: "before → after", or (once) the one value both columns share."""
    return values[0] if once and len(set(values)) == 1 else " → ".join(values)


def stage_table(columns: dict[str, dict[str, list[Run]]], floor: list[Run],
                tolerated: dict[str, dict[int, str]]) -> list[str]:
    """The per-stage table; with two columns each cell reads "before → after", and a last column
    gives after's median wall over before's."""
    labels = list(columns)
    ab = len(labels) == 2
    fl = summarise(floor)
    head = "| stage | wall s (median) | runs | CPU s (median) | peak RSS MiB | ≤ 1 GiB | × floor | status |"
    rule = "| --- | ---: | --- | ---: | ---: | --- | ---: | --- |"
    lines = [head + (" after ÷ before |" if ab else ""), rule + (" ---: |" if ab else "")]
    fl_runs = " ".join(f"{w:.1f}" for w in fl.walls)
    lines.append(f"| json.load floor | {fl.wall:.1f} | {fl_runs} | {fl.cpu:.1f} | {fl.rss:.0f} "
                 f"| {'yes' if fl.rss <= MIB_LIMIT else 'no'} | 1.00 | {status(fl.code, {})} |"
                 + (" |" if ab else ""))
    for stage in columns[labels[-1]]:
        s = [summarise(columns[c][stage]) for c in labels]
        multiple = [statistics.median(round_multiples(columns[c], floor, (stage,))) for c in labels]
        row = [stage, _cell([f"{x.wall:.1f}" for x in s]),
               _cell([" ".join(f"{w:.1f}" for w in x.walls) for x in s]),
               _cell([f"{x.cpu:.1f}" for x in s]), _cell([f"{x.rss:.0f}" for x in s]),
               _cell(["yes" if x.rss <= MIB_LIMIT else "no" for x in s], once=True),
               _cell([f"{m:.2f}" for m in multiple]),
               _cell([status(x.code, tolerated.get(stage, {})) for x in s], once=True)]
        if ab:
            row.append(f"{s[1].wall / s[0].wall:.2f}")
        lines.append("| " + " | ".join(row) + " |")
    return lines


def path_lines(columns: dict[str, dict[str, list[Run]]], floor: list[Run]) -> list[str]:
    """One line per pipeline multiple (PATHS): each column's median of its rounds' multiples, the
    rounds, and the verdict against the target (of this checkout, the last column)."""
    out = []
    for label, stages, target in PATHS:
        rounds = {c: round_multiples(col, floor, stages) for c, col in columns.items()}
        med = {c: statistics.median(rs) for c, rs in rounds.items()}
        said = "; ".join(f"{c} {med[c]:.2f}× (rounds {' '.join(f'{x:.2f}' for x in rs)})"
                         for c, rs in rounds.items())
        out.append(f"{label}: {said}; {verdict(med[list(columns)[-1]], target)}")
    return out


def rss_line(column: dict[str, list[Run]], floor: list[Run]) -> str:
    """Which stages (the floor included) went over 1 GiB peak RSS, and the largest."""
    peaks = {"json.load floor": summarise(floor).rss} | {s: summarise(r).rss for s, r in column.items()}
    over = [f"{s} {m:.0f}" for s, m in peaks.items() if m > MIB_LIMIT]
    top = max(peaks, key=peaks.get)
    said = f"{len(over)} of {len(peaks)} over ({', '.join(over)})" if over else f"none of {len(peaks)} over"
    return (f"peak RSS per stage, target ≤ {MIB_LIMIT} MiB: {said}; the largest {top} {peaks[top]:.0f} MiB: "
            f"{'met' if not over else 'missed'}")
