"""``make bench``: wall seconds, CPU seconds and peak RSS of every stage of the data path, on the
full train+valid data, as multiples of the same round's ``json.load`` floor; with ``--baseline
REF``, an A/B of that ref's code against this checkout's, in the same run.

Each stage runs in its own process (``python -m``/``-c`` from its checkout's root, so that
checkout's code is imported; its CPU and peak RSS include its worker processes, read from
``wait4``: the RSS is the largest single process's), in pipeline order, on a scratch folder of its
checkout's own: ingest (``force``: it parses again), replay (``--force``), replay into an empty
folder (ingest inside, as a fresh ``make replay``: its peak RSS), the build of the nine
(into an empty folder), the extended config's build into it (as ``make build``), ``validate`` and
``validate --alfred --replay`` (of both configs), ``audit`` and the reference rule's predictions
(``prompts --rule``) graded by ``score``. The floor is plain ``json.load`` of the same
traj_data.json files in one process, once a round. With a baseline, every stage of a round runs
for both checkouts back to back (the baseline first in odd rounds, this checkout first in even
ones), so both see the same minute of the machine and the same floor. ``--repeat`` rounds
(default 3) give each stage's median; the pipeline's multiples are taken per round, then their
median. A shared 2-core machine's speed drifts by ±15 % (more under other agents' load, printed)
from one run to the next: read the spread, and compare code only within one A/B run.

    python benchmarks/run.py --alfred ../shared/alfred [--splits train,valid_seen,valid_unseen]
        [--baseline main]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.bench_report import Run, failed, path_lines, rss_line, stage_table  # noqa: E402
from benchmarks.bench_stages import (  # noqa: E402
    FRESH_DIR,
    FRESH_REPLAY,
    TOLERATED,
    export_ref,
    floor_command,
    stage_commands,
    timed,
    unpack,
    warm,
)


class Checkout(NamedTuple):
    root: Path  # the code: this checkout's root, or the baseline's files exported into the scratch
    scratch: Path  # its own replay, corpus and prompts
    said: str  # how the report names it


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--alfred", default=os.environ.get("ALFRED_DATA", str(ROOT.parent / "shared" / "alfred")))
    ap.add_argument("--splits", default="train,valid_seen,valid_unseen")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--max-per-type", type=int, default=14, help="the build's cap (the release's: 14)")
    ap.add_argument("--priors", default=str(ROOT / "releases" / "v7" / "priors.json"),
                    help="priors.json the nine's build reuses when --splits has no train")
    ap.add_argument("--baseline", metavar="REF",
                    help="git ref whose code runs every stage beside this checkout's (an A/B); default none")
    ap.add_argument("--keep", help="scratch folder to use and keep (default: a temp folder, removed)")
    ap.add_argument("--repeat", type=int, default=3, help="rounds of every stage")
    return ap.parse_args(argv)


def describe_head() -> str:
    """This checkout's commit, and whether it has changes not committed (they are what runs)."""
    git = ["git", "-C", str(ROOT)]
    head = subprocess.run(git + ["rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    head = head.stdout.strip()
    dirty = subprocess.run(git + ["status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    return f"{head or 'unknown'}{' + uncommitted changes' if dirty else ''}"


def prepare(stage: str, scratch: Path) -> None:
    """What a stage needs before it is timed: the build, and the replay run as a fresh machine runs
    it, write into an empty folder."""
    if stage == "build":
        shutil.rmtree(scratch / "corpus", ignore_errors=True)
    if stage == FRESH_REPLAY:
        shutil.rmtree(scratch / FRESH_DIR, ignore_errors=True)
    if stage == "prompts --rule":
        (scratch / "prompts").mkdir(parents=True, exist_ok=True)


def one_round(r: int, checkouts: dict[str, Checkout], cmds: dict, raw: Path,
              runs: dict[str, dict[str, list[Run]]], floor: list[Run]) -> None:
    """Round r: the floor, then each stage for every checkout back to back (order swapped each round)."""
    print(f"round {r + 1}: json.load floor ...", file=sys.stderr)
    warm(raw)  # the floor is json.load of files in the page cache
    floor.append(timed(floor_command(raw), ROOT))
    order = list(checkouts) if r % 2 == 0 else list(reversed(checkouts))
    for stage in next(iter(cmds.values())):
        for label in order:
            print(f"round {r + 1}: {stage} ({label}) ...", file=sys.stderr)
            prepare(stage, checkouts[label].scratch)
            runs[label][stage].append(timed(cmds[label][stage], checkouts[label].root))


def checkouts_for(args: argparse.Namespace, scratch: Path) -> dict[str, Checkout]:
    """"after" (this checkout) alone, or "before" (the baseline, exported into the scratch) and "after"."""
    this = Checkout(ROOT, scratch / "after", f"this checkout ({describe_head()})")
    if not args.baseline:
        return {"after": this}
    src = scratch / "baseline-src"
    shutil.rmtree(src, ignore_errors=True)
    commit = export_ref(ROOT, args.baseline, src)
    return {"before": Checkout(src, scratch / "before", f"{args.baseline} ({commit[:7]})"), "after": this}


def report(args: argparse.Namespace, checkouts: dict[str, Checkout], runs: dict, floor: list[Run],
           load: tuple[float, float]) -> None:
    who = "; ".join(f"{label} = {c.said}" for label, c in checkouts.items())
    print(f"\nqagen benchmark — splits {args.splits}, {os.cpu_count()} cores, workers {args.workers}, "
          f"{args.repeat} rounds, load average {load[0]:.1f} before / {load[1]:.1f} after; {who}\n")
    print("\n".join(stage_table(runs, floor, TOLERATED)))
    print()
    print("\n".join(path_lines(runs, floor)))
    for label, column in runs.items():
        print(f"{label}: {rss_line(column, floor)}")


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    alfred = Path(args.alfred).resolve()
    splits = args.splits.split(",")
    scratch = Path(args.keep).resolve() if args.keep else Path(tempfile.mkdtemp(prefix="qagen-bench-"))
    scratch.mkdir(parents=True, exist_ok=True)
    try:
        checkouts = checkouts_for(args, scratch)
        cmds = {label: stage_commands(c.scratch, alfred, splits, args.workers, args.max_per_type,
                                      Path(args.priors).resolve()) for label, c in checkouts.items()}
        print(f"unpacking {args.splits} for the floor (not timed) ...", file=sys.stderr)
        unpack(alfred, splits, scratch / "raw")
        load = os.getloadavg()[0]
        runs = {label: {stage: [] for stage in cmds[label]} for label in checkouts}
        floor: list[Run] = []
        for r in range(args.repeat):
            one_round(r, checkouts, cmds, scratch / "raw", runs, floor)
        report(args, checkouts, runs, floor, (load, os.getloadavg()[0]))
        bad = failed(runs, TOLERATED)
        if bad:
            print(f"failed: {', '.join(bad)}", file=sys.stderr)
        return 1 if bad else 0
    finally:
        if not args.keep:
            shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
