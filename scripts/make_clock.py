"""``make all``'s clock: each step of the run notes when it starts, and ``all`` prints how long each
took once the last is done. Standard library only: it runs before the venv exists.

    python3 scripts/make_clock.py --file build/timings --run RUN mark venv
    python3 scripts/make_clock.py --file build/timings --run RUN report

A mark is one line, ``<run> <unix seconds> <step>``; a step lasts until the next mark of the same
run (the last one until the report). The run id tells this ``make`` from earlier ones appending to
the same file. A step that was up to date (a venv already installed) notes nothing and is not listed.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def durations(lines: list[str], run: str, end: float) -> list[tuple[str, float]]:
    """The run's steps in the order they started, each with its wall seconds."""
    marks = []
    for line in lines:
        parts = line.split()
        if len(parts) == 3 and parts[0] == run:
            marks.append((float(parts[1]), parts[2]))
    marks.sort()
    ends = [t for t, _ in marks[1:]] + [end] if marks else []
    return [(step, stop - start) for (start, step), stop in zip(marks, ends, strict=True)]


def table(steps: list[tuple[str, float]]) -> str:
    """A Markdown table of the steps' seconds, their share and the total."""
    total = sum(s for _, s in steps)
    rows = ["| step | wall s | share |", "| --- | ---: | ---: |"]
    rows += [f"| {step} | {s:.1f} | {100 * s / total if total else 0:.0f} % |" for step, s in steps]
    rows.append(f"| total | {total:.1f} | |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", required=True, type=Path, help="the marks file (appended to)")
    ap.add_argument("--run", required=True, help="this make run's id")
    ap.add_argument("action", choices=("mark", "report"))
    ap.add_argument("step", nargs="?", help="the step that starts now (mark)")
    args = ap.parse_args(argv)
    if args.action == "mark":
        if not args.step:
            ap.error("mark needs the step's name")
        args.file.parent.mkdir(parents=True, exist_ok=True)
        with args.file.open("a") as fh:
            fh.write(f"{args.run} {time.time():.3f} {args.step}\n")
        return 0
    lines = args.file.read_text().splitlines() if args.file.is_file() else []
    steps = durations(lines, args.run, time.time())
    if not steps:
        print("make all: every step was up to date", file=sys.stderr)
        return 0
    print(f"\nmake all, wall seconds per step (this machine; marks in {args.file}):\n")
    print(table(steps))
    return 0


if __name__ == "__main__":
    sys.exit(main())
