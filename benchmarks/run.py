"""``make bench``: wall seconds and peak RSS of every stage on the full train+valid data.

Each stage runs in its own process (its peak RSS is that process's own, read from
``wait4``), in pipeline order, on a scratch folder. The floor is plain ``json.load`` of the
same traj_data.json files in one process, measured in the same run; every stage is reported
beside its ratio to that floor. Ingest and replay run once; then the floor, the build (from
an empty output folder) and the plain validate run in turn, ``--repeat`` rounds (default 3),
and report their median: a shared 2-core machine's speed drifts by ±15 % from one run to
the next, and taking turns gives the floor and the build the same machine.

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
BIN = Path(sys.executable).parent

INGEST = """
import sys
from qagen.ingest import ingest
ingest(sys.argv[1], sys.argv[2].split(","), sys.argv[3], progress=False)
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


def timed(cmd: list[str]) -> tuple[float, float, int]:
    """Run cmd; return (wall seconds, peak RSS MiB, exit code)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        print(f"  ! {' '.join(cmd)} exited {code}\n{err[-2000:]}", file=sys.stderr)
    return wall, usage.ru_maxrss / 1024, code  # ru_maxrss is KiB on Linux


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--alfred", default=os.environ.get("ALFRED_DATA", str(ROOT.parent / "shared" / "alfred")))
    ap.add_argument("--splits", default="train,valid_seen,valid_unseen")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--keep", help="scratch folder to use and keep (default: a temp folder, removed)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of the floor, build and validate (median)")
    args = ap.parse_args()
    alfred = Path(args.alfred).resolve()
    splits = args.splits.split(",")
    scratch = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="qagen-bench-"))
    scratch.mkdir(parents=True, exist_ok=True)
    replay_dir, corpus = scratch / "replay", scratch / "corpus"
    py = sys.executable
    stages = [
        ("json.load floor", [py, "-c", FLOOR, str(scratch / "raw")]),
        (
            "ingest (archives → episodes)",
            [
                py,
                "-c",
                INGEST,
                str(alfred),
                args.splits,
                str(replay_dir),
            ],
        ),
        (
            "replay geometry",
            [
                str(BIN / "replay"),
                "--splits",
                args.splits,
                "--out",
                str(replay_dir),
                "--alfred",
                str(alfred),
                "--backend",
                "geometry",
                "--workers",
                str(args.workers),
            ],
        ),
        (
            "build",
            [
                str(BIN / "qagen"),
                "build",
                "--alfred",
                str(alfred),
                "--replay",
                str(replay_dir),
                "--out",
                str(corpus),
                "--max-per-type",
                "10",
                "--seed",
                "0",
            ],
        ),
        ("validate", [str(BIN / "qagen"), "validate", str(corpus)]),
        (
            "validate --alfred --replay",
            [
                str(BIN / "qagen"),
                "validate",
                str(corpus),
                "--alfred",
                str(alfred),
                "--replay",
                str(replay_dir),
            ],
        ),
    ]
    try:
        print(f"unpacking {args.splits} for the floor (not timed) ...", file=sys.stderr)
        unpack(alfred, splits, scratch / "raw")
        # Inputs first (once), then rounds of floor → build → validate, so that the floor and
        # the stages measured against it see the same state of the machine; the raw files are
        # read once, untimed, before each floor run (the floor is json.load of cached files).
        order = [1, 2] + [i for _ in range(args.repeat) for i in (0, 3, 4)] + [5]
        runs: dict[int, list] = {i: [] for i in range(len(stages))}
        for i in order:
            name, cmd = stages[i]
            print(f"running {name} ({len(runs[i]) + 1}) ...", file=sys.stderr)
            if i == 0:
                warm(scratch / "raw")
            if name == "build":
                shutil.rmtree(corpus, ignore_errors=True)
            runs[i].append(timed(cmd))
        rows = []
        for i, (name, _) in enumerate(stages):
            walls = sorted(w for w, _, _ in runs[i])
            rows.append((name, statistics.median(walls), max(r for _, r, _ in runs[i]),
                         max((c for _, _, c in runs[i]), key=abs), walls))
        floor = rows[0][1]
        print(f"\nqagen benchmark — splits {args.splits}, {os.cpu_count()} cores, workers {args.workers}\n")
        print("| stage | wall s (median) | runs | peak RSS MiB | × floor | status |")
        print("| --- | ---: | --- | ---: | ---: | --- |")
        for name, wall, rss, code, walls in rows:
            status = "ok" if code == 0 else f"exit {code}"
            runs = " ".join(f"{w:.1f}" for w in walls)
            print(f"| {name} | {wall:.1f} | {runs} | {rss:.0f} | {wall / floor:.2f} | {status} |")
        return 0 if all(r[3] == 0 for r in rows) else 1
    finally:
        if not args.keep:
            shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
