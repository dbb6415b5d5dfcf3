"""benchmarks/run.py's report on fixed, hand-made timings: each stage's medians, the multiples of
the same round's floor and their verdicts against the targets (whole path ≤ 8×, replay + build of
the nine ≤ 4×, every stage ≤ 1 GiB), the A/B table's two columns and ratio, and which exit codes
fail the benchmark. No stage is run."""

from __future__ import annotations

import pytest

from benchmarks.bench_report import (
    Run,
    failed,
    path_lines,
    round_multiples,
    rss_line,
    stage_table,
    summarise,
    verdict,
)

WHOLE = ("replay geometry", "build", "build --config extended", "validate --alfred --replay")
TOLERATED = {"audit": {1: "targets missed"}}


def column(walls: dict[str, list[float]], rss: float = 500.0, codes: dict[str, int] | None = None):
    """Runs by stage from each round's wall seconds (CPU = wall, the given RSS and exit codes)."""
    codes = codes or {}
    return {s: [Run(w, w, rss, codes.get(s, 0)) for w in ws] for s, ws in walls.items()}


def floor(*walls: float) -> list[Run]:
    return [Run(w, w, 66.0, 0) for w in walls]


def test_summary_is_the_median_wall_and_cpu_the_largest_rss_and_the_worst_code():
    s = summarise([Run(3.0, 5.0, 100.0, 0), Run(1.0, 2.0, 900.0, -9), Run(2.0, 9.0, 300.0, 1)])
    assert (s.wall, s.cpu, s.rss, s.code, s.walls) == (2.0, 5.0, 900.0, -9, (3.0, 1.0, 2.0))


def test_multiples_are_of_each_rounds_own_floor():
    col = column({"replay geometry": [4.0, 9.0], "build": [2.0, 3.0]})
    # round 1: (4 + 2) / 2; round 2: (9 + 3) / 4 — not the sums over the median floor (18 / 3)
    assert round_multiples(col, floor(2.0, 4.0), ("replay geometry", "build")) == [3.0, 3.0]


@pytest.mark.parametrize("value, target, said", [
    (8.0, 8.0, "target ≤ 8×: met"), (8.01, 8.0, "target ≤ 8×: missed"), (3.0, None, "no target")])
def test_verdict_holds_at_the_target_and_misses_above_it(value, target, said):
    assert verdict(value, target) == said


def test_path_lines_give_each_columns_median_and_the_verdict_of_this_checkout():
    walls = {"ingest (archives → episodes)": [1.0, 1.0, 1.0], "replay geometry": [2.0, 3.0, 2.0],
             "build": [1.0, 2.0, 2.0], "build --config extended": [3.0, 4.0, 3.0],
             "validate --alfred --replay": [2.0, 3.0, 2.0]}
    after = column(walls)
    before = column({s: [2 * w for w in ws] for s, ws in walls.items()})
    lines = path_lines({"before": before, "after": after}, floor(1.0, 1.5, 1.0))
    # whole path, after: rounds 8/1, 12/1.5, 9/1 → median 8.00 (met); before doubles every stage: 16
    assert lines[0].endswith("before 16.00× (rounds 16.00 16.00 18.00); after 8.00× (rounds 8.00 8.00 9.00); "
                             "target ≤ 8×: met")
    # replay + build of the nine, after: 3/1, 5/1.5, 4/1 → median 3.33 (met)
    assert lines[1] == ("replay + build of the nine: before 6.67× (rounds 6.00 6.67 8.00); after 3.33× "
                        "(rounds 3.00 3.33 4.00); target ≤ 4×: met")
    assert lines[2].startswith("ingest + replay + build: ") and lines[2].endswith("no target")


def test_one_column_table_has_no_ratio_and_reads_the_tolerated_exit():
    col = column({"build": [10.0, 12.0], "audit": [4.0, 5.0]}, codes={"audit": 1})
    lines = stage_table({"after": col}, floor(2.0, 3.0), TOLERATED)
    assert lines[0].count("|") == 9 and "after ÷ before" not in lines[0]
    assert lines[2] == "| json.load floor | 2.5 | 2.0 3.0 | 2.5 | 66 | yes | 1.00 | ok |"
    # build's multiple: median of 10/2 and 12/3
    assert lines[3] == "| build | 11.0 | 10.0 12.0 | 11.0 | 500 | yes | 4.50 | ok |"
    assert lines[4].endswith("| targets missed |")


def test_ab_table_reads_before_then_after_and_after_over_before():
    before = column({"build": [10.0, 10.0]}, rss=1500.0)
    after = column({"build": [5.0, 7.0]}, rss=800.0, codes={"build": 2})
    row = stage_table({"before": before, "after": after}, floor(1.0, 1.0), TOLERATED)[3]
    assert row == ("| build | 10.0 → 6.0 | 10.0 10.0 → 5.0 7.0 | 10.0 → 6.0 | 1500 → 800 | no → yes "
                   "| 10.00 → 6.00 | ok → exit 2 | 0.60 |")
    same = stage_table({"before": after, "after": after}, floor(1.0, 1.0), TOLERATED)[3]
    assert "| yes | 6.00 → 6.00 | exit 2 | 1.00 |" in same  # a shared word is said once


def test_only_an_exit_the_stage_does_not_tolerate_fails_the_benchmark():
    col = column({"audit": [1.0], "score": [1.0], "build": [1.0]}, codes={"audit": 1, "score": 3})
    assert failed({"after": col}, TOLERATED) == ["after: score"]
    col = column({"audit": [1.0]}, codes={"audit": 2})  # audit's 1 is a missed target; 2 is not
    assert failed({"before": col}, TOLERATED) == ["before: audit"]


def test_rss_line_names_each_stage_over_one_gib():
    col = {"build": [Run(1.0, 1.0, 2210.0, 0)], "replay geometry": [Run(1.0, 1.0, 913.0, 0)]}
    assert rss_line(col, floor(1.0)) == ("peak RSS per stage, target ≤ 1024 MiB: 1 of 3 over (build 2210); "
                                         "the largest build 2210 MiB: missed")
    col["build"] = [Run(1.0, 1.0, 1024.0, 0)]
    assert rss_line(col, floor(1.0)).endswith("none of 3 over; the largest build 1024 MiB: met")
