"""scripts/make_clock.py, ``make all``'s clock: a step lasts from its mark to the next mark of the
same run (the last one to the report), another run's marks in the same file are not counted, and
the table gives each step's seconds, share and the total. Driven through its command line too."""

from __future__ import annotations

import pytest

from .scripts import load_script

clock = load_script("scripts/make_clock.py", "make_clock")


def test_each_step_lasts_until_the_next_mark_of_its_run():
    lines = ["r1 100.0 venv", "old 101.0 replay", "r1 103.5 install", "r1 110.0 data", "bad line",
             "r1 111.0 replay"]
    assert clock.durations(lines, "r1", end=121.0) == [("venv", 3.5), ("install", 6.5), ("data", 1.0),
                                                       ("replay", 10.0)]
    assert clock.durations(lines, "r2", end=121.0) == []


def test_table_has_shares_and_the_total():
    assert clock.table([("build", 30.0), ("validate", 10.0)]).splitlines() == [
        "| step | wall s | share |", "| --- | ---: | ---: |", "| build | 30.0 | 75 % |",
        "| validate | 10.0 | 25 % |", "| total | 40.0 | |"]


def test_marks_then_report_through_the_command_line(tmp_path, capsys):
    marks = tmp_path / "build" / "timings"
    for step in ("data", "replay"):
        assert clock.main(["--file", str(marks), "--run", "7-1", "mark", step]) == 0
    assert clock.main(["--file", str(marks), "--run", "7-1", "report"]) == 0
    out = capsys.readouterr().out
    assert "| data |" in out and "| replay |" in out and "| total |" in out
    assert [ln.split()[2] for ln in marks.read_text().splitlines()] == ["data", "replay"]
    with pytest.raises(SystemExit):
        clock.main(["--file", str(marks), "--run", "7-1", "mark"])  # a mark names its step
