"""``make bench``'s stages: the command lines of each stage for one checkout, and how one is timed.

A stage is one or more commands run in turn from a checkout's root (cwd and PYTHONPATH, so that
checkout's ``qagen`` and ``replay`` are imported, whichever is installed in the venv), on that
checkout's own scratch folder. The floor reads the unpacked files and imports nothing of either.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tarfile
import time
from pathlib import Path

import zstandard

from benchmarks.bench_report import Run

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

FRESH_REPLAY = "replay, empty folder (ingest inside)"
FRESH_DIR = "fresh-replay"  # that stage's folder under a checkout's scratch, emptied before each run

# Exit codes a stage may end with that are not a failure of the benchmark: the audit exits 1 when a
# baseline beats a target that must hold, as it does on a corpus of a few splits (the rest is timed).
TOLERATED = {"audit": {1: "targets missed"}}


def audit_splits(splits: list[str]) -> tuple[str, str]:
    """The audit's fitting split (train, else the first) and the splits it scores (the others, else
    the fitting one): a run of the valid splits alone still audits something."""
    fit = "train" if "train" in splits else splits[0]
    return fit, ",".join(s for s in splits if s != fit) or fit


def eval_splits(splits: list[str]) -> list[str]:
    """The splits the rule reader answers and `score` grades: the valid ones (train if none)."""
    return [s for s in splits if s != "train"] or splits


def stage_commands(scratch: Path, alfred: Path, splits: list[str], workers: int, max_per_type: int,
                   priors: Path) -> dict[str, list[list[str]]]:
    """Each stage's commands, in pipeline order, for one checkout's scratch folder."""
    py, w, joined = sys.executable, str(workers), ",".join(splits)
    replay_dir, corpus, prompts = scratch / "replay", scratch / "corpus", scratch / "prompts"
    qagen = [py, "-m", "qagen.cli"]
    # Without train, the build has no split to fit its priors on: it reuses a saved priors.json.
    nine_priors = [] if "train" in splits else ["--priors", str(priors)]
    fit, scored = audit_splits(splits)

    def replay(out: Path, *more: str) -> list[str]:  # replay.cli has no __main__: main(), as `replay` does
        return [py, "-c", "from replay.cli import main; main()", "--splits", joined, "--out", str(out),
                "--alfred", str(alfred), "--backend", "geometry", "--workers", w, *more]

    return {
        "ingest (archives → episodes)": [[py, "-c", INGEST, str(alfred), joined, str(replay_dir), w]],
        "replay geometry": [replay(replay_dir, "--force")],
        # as a fresh `make replay` runs: into an empty folder, ingest inside the same process (its
        # peak RSS is what a fresh machine sees; its time is in no pipeline multiple)
        FRESH_REPLAY: [replay(scratch / FRESH_DIR)],
        "build": [qagen + ["build", "--alfred", str(alfred), "--replay", str(replay_dir),
                           "--out", str(corpus), "--splits", joined, "--max-per-type", str(max_per_type),
                           "--seed", "0", *nine_priors]],
        # as `make build`: the extended config into the corpus, named in its manifest (validate checks both)
        "build --config extended": [qagen + ["build", "--config", "extended", "--replay", str(replay_dir),
                                             "--out", str(corpus), "--force", "--splits", joined,
                                             "--priors", str(corpus / "priors.json"), "--seed", "0"]],
        "validate": [qagen + ["validate", str(corpus)]],
        "validate --alfred --replay": [qagen + ["validate", str(corpus), "--alfred", str(alfred),
                                                "--replay", str(replay_dir)]],
        "audit": [qagen + ["audit", str(corpus), "--train-split", fit, "--eval-splits", scored, "-q"]],
        # the reference rule reads each prompt's episode text; its predictions are what `score` grades
        "prompts --rule": [qagen + ["prompts", "--release", str(corpus), "--split", s, "--rule", "-q",
                                    "--out", str(prompts / f"{s}.jsonl")] for s in eval_splits(splits)],
        "score": [qagen + ["score", str(prompts / f"{s}.predictions.jsonl"), "--release", str(corpus),
                           "--splits", s] for s in eval_splits(splits)],
    }


def timed(cmds: list[list[str]], cwd: Path) -> Run:
    """Run each command from cwd (a checkout's root) in turn; the wall and CPU seconds summed, the
    largest peak RSS (MiB) and the first non-zero exit code (the stage stops there)."""
    env = os.environ | {"PYTHONPATH": str(cwd)}  # that checkout's code alone, whatever the caller's path
    wall = cpu = rss = 0.0
    for cmd in cmds:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        # the stderr pipe is read after the exit: a stage writes a few lines of progress and errors there
        _, status, usage = os.wait4(proc.pid, 0)
        wall += time.perf_counter() - t0
        cpu += usage.ru_utime + usage.ru_stime
        rss = max(rss, usage.ru_maxrss / 1024)  # maxrss: KiB on Linux
        code = os.waitstatus_to_exitcode(status)
        err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
        if code != 0:
            print(f"  ! {' '.join(cmd)} exited {code}\n{err[-2000:]}", file=sys.stderr)
            return Run(wall, cpu, rss, code)
    return Run(wall, cpu, rss, 0)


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


def floor_command(raw: Path) -> list[list[str]]:
    return [[sys.executable, "-c", FLOOR, str(raw)]]


def export_ref(repo: Path, ref: str, dest: Path) -> str:
    """Write the ref's tracked files (its releases aside: frozen data no stage reads) into dest,
    without touching the repository's worktrees; returns the commit it names."""
    commit = subprocess.run(["git", "-C", str(repo), "rev-parse", "--verify", f"{ref}^{{commit}}"],
                            check=True, capture_output=True, text=True).stdout.strip()
    dest.mkdir(parents=True)
    archive = subprocess.Popen(["git", "-C", str(repo), "archive", commit, "--", ".", ":(exclude)releases"],
                               stdout=subprocess.PIPE)
    subprocess.run(["tar", "-x", "-C", str(dest)], stdin=archive.stdout, check=True)
    if archive.wait() != 0:
        raise SystemExit(f"git archive {ref} failed")
    return commit
