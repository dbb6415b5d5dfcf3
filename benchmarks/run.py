"""``make bench``: wall seconds, CPU seconds and peak RSS of every stage on the full train+valid data.

Each stage runs in its own process from this checkout (``python -m``/``-c``; its CPU and peak RSS
include its worker processes, read from ``wait4``: the RSS is the largest single process's),
in pipeline order, on a scratch folder. The floor is plain ``json.load`` of the same
traj_data.json files in one process. A round runs the floor, ingest (``force``: it parses
again), replay (``--force``), the build (into an empty folder), the extended config's build into it
(as ``make build``) and ``validate`` (of both configs) in turn, so
every stage of a round sees the same state of the machine as that round's floor; ``--repeat``
rounds (default 3) give each stage's median, and the pipeline's ratio (ingest + replay + build
over the floor) is taken per round, then its median. A shared 2-core machine's speed drifts by
±15 % (more under other agents' load, printed) from one run to the next: read the spread.

    python benchmarks/run.py --alfred ../shared/alfred [--splits train,valid_seen,valid_unseen]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import zstandard

ROOT = Path(__file__).resolve().parent.parent

INGEST = """
import sys
from qagen.sources.ingest import ingest
ingest(sys.argv[1], sys.argv[2].split(","), sys.argv[3], progress=False, force=True, workers=int(sys.argv[4]))
"""

FLOOR = """
import json, sys
from pathlib import Path
n = 0
for f in sorted(Path(sys.argv[1]).rglob("traj_data.json")):
    with open(f) as fh:
        json.load(fh)
    n += 1
print(n, "files")
"""


def unpack(alfred: Path, splits: list[str], dest: Path) -> None:
    """Unpack the archives once (not timed): the floor reads plain files."""
    for split in splits:
        archive = alfred / f"json_2.1.0_{split}.tar.zst"
        dctx = zstandard.ZstdDecompressor(max_window_size=2**27)
        with open(archive, "rb") as fh, dctx.stream_reader(fh) as r, tarfile.open(fileobj=r, mode="r|") as t:
            t.extractall(dest, filter="data")


def warm(raw: Path) -> None:
    """Read every traj_data.json once (untimed): the floor reads files from the page cache."""
    for f in raw.rglob("traj_data.json"):
        f.read_bytes()


def timed(cmd: list[str]) -> tuple[float, float, float, int]:
    """Run cmd; return (wall seconds, CPU seconds, peak RSS MiB, exit code)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        print(f"  ! {' '.join(cmd)} exited {code}\n{err[-2000:]}", file=sys.stderr)
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, code  # maxrss: KiB on Linux


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--alfred", default=os.environ.get("ALFRED_DATA", str(ROOT.parent / "shared" / "alfred")))
    ap.add_argument("--splits", default="train,valid_seen,valid_unseen")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--keep", help="scratch folder to use and keep (default: a temp folder, removed)")
    ap.add_argument("--repeat", type=int, default=3, help="rounds of floor, ingest, replay, build, validate")
    args = ap.parse_args()
    alfred = Path(args.alfred).resolve()
    splits = args.splits.split(",")
    scratch = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="qagen-bench-"))
    scratch.mkdir(parents=True, exist_ok=True)
    replay_dir, corpus = scratch / "replay", scratch / "corpus"
    py, w = sys.executable, str(args.workers)
    stages = {
        "json.load floor": [py, "-c", FLOOR, str(scratch / "raw")],
        "ingest (archives → episodes)": [py, "-c", INGEST, str(alfred), args.splits, str(replay_dir), w],
        # replay.cli has no __main__: call its main() as the `replay` script does
        "replay geometry": [py, "-c", "from replay.cli import main; main()", "--splits", args.splits,
                            "--out", str(replay_dir), "--alfred", str(alfred), "--backend", "geometry",
                            "--workers", w, "--force"],
        "build": [py, "-m", "qagen.cli", "build", "--alfred", str(alfred), "--replay", str(replay_dir),
                  "--out", str(corpus), "--max-per-type", "10", "--seed", "0"],
        # as `make build`: the extended config into the corpus, named in its manifest (validate checks both)
        "build --config extended": [py, "-m", "qagen.cli", "build", "--config", "extended", "--replay",
                                    str(replay_dir), "--out", str(corpus), "--force",
                                    "--priors", str(corpus / "priors.json"), "--seed", "0"],
        "validate": [py, "-m", "qagen.cli", "validate", str(corpus)],
        "validate --alfred --replay": [py, "-m", "qagen.cli", "validate", str(corpus),
                                       "--alfred", str(alfred), "--replay", str(replay_dir)],
    }
    names = list(stages)
    floor, pipeline = names[0], names[1:4]
    try:
        print(f"unpacking {args.splits} for the floor (not timed) ...", file=sys.stderr)
        unpack(alfred, splits, scratch / "raw")
        load = os.getloadavg()[0]
        runs: dict[str, list] = {n: [] for n in names}
        for r in range(args.repeat):
            for name in names[:-1]:
                print(f"round {r + 1}: {name} ...", file=sys.stderr)
                if name == floor:
                    warm(scratch / "raw")  # the floor is json.load of files in the page cache
                if name == "build":
                    shutil.rmtree(corpus, ignore_errors=True)
                runs[name].append(timed(stages[name]))
        runs[names[-1]].append(timed(stages[names[-1]]))  # the slowest, once
        med = {n: statistics.median(x[0] for x in runs[n]) for n in names}
        print(f"\nqagen benchmark — splits {args.splits}, {os.cpu_count()} cores, workers {args.workers}, "
              f"{args.repeat} rounds, load average {load:.1f} before / {os.getloadavg()[0]:.1f} after\n")
        print("| stage | wall s (median) | runs | CPU s (median) | peak RSS MiB | × floor | status |")
        print("| --- | ---: | --- | ---: | ---: | ---: | --- |")
        for n in names:
            walls = " ".join(f"{x[0]:.1f}" for x in runs[n])
            cpu = statistics.median(x[1] for x in runs[n])
            rss = max(x[2] for x in runs[n])
            code = max((x[3] for x in runs[n]), key=abs)
            status = "ok" if code == 0 else f"exit {code}"
            ratio = med[n] / med[floor]
            print(f"| {n} | {med[n]:.1f} | {walls} | {cpu:.1f} | {rss:.0f} | {ratio:.2f} | {status} |")
        ratios = sorted(sum(runs[n][r][0] for n in pipeline) / runs[floor][r][0] for r in range(args.repeat))
        print(f"\ningest + replay + build: {statistics.median(ratios):.2f}× the floor (median of the rounds' "
              f"ratios; rounds {' '.join(f'{x:.2f}' for x in ratios)}); build alone "
              f"{med['build'] / med[floor]:.2f}×")
        return 0 if all(x[3] == 0 for n in names for x in runs[n]) else 1
    finally:
        if not args.keep:
            shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
