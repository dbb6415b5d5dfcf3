"""The paper's zero-shot transfer (its Table 3): can questions about held-out objects teach a
model to name them in long summaries it never saw them in?

Five arms per seed, the same symbolic features, model, seeded train sample and epochs; each
holdout arm trains on no summary of the held-out set's train episodes and differs only in the
questions those episodes keep:

  keep         every question type                (the paper: transfer)
  drop         none                               (no transfer possible)
  temporal     the four just-before / just-after types
  nontemporal  the five yes/no and either/or types
  reference    nothing held out (the held-out summaries are trained: the ceiling)

Seed ``s`` trains with seed ``s`` on holdout set ``s`` of ``<out>/holdout.json``, which this
script draws from the release with ``qagen.release.holdout.make_holdout(release, --holdout-seed)``
(movable object types; ``releases/v1``'s own holdout.json predates that rule). Each run is
scored on valid_seen and valid_unseen: every episode of the set (long summaries: exact match,
held-out object recall, ROUGE-L, BLEU; questions: accuracy) and a seeded sample of
``--eval-other`` other episodes per split.

    python benchmarks/zero_shot.py --release releases/v4 --replay build/release-replay \\
        --seeds 0,1,2 --out build/zero-shot-v4

Every arm trains with TrainConfig's defaults (the protocol that learns: words for the frames,
queries starting as keys, the match loss, shuffled length-grouped batches, 6 questions per type
and 2 per temporal type) but for the options below, which this script derives from TrainConfig
(``qagen.train.options``); the paper's own mix is ``--features symbolic --questions-per-type 1
--no-shuffle-examples ...`` as on ``qagen train``.

A run whose ``bench.json`` exists is not redone (one cut off mid-training resumes from its
last epoch checkpoint), so an interrupted benchmark resumes
and another release only needs another ``--release`` and ``--out``. Writes per run
``<out>/seed<s>/<arm>/`` and ``<out>/report.md`` / ``report.json`` (tables, deltas, commands,
wall seconds). No threshold: the report states the numbers, whatever they are.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.zero_shot_report import ARMS, deltas, seed_md, summarize, summary_table  # noqa: E402
from qagen.plumbing.fileio import read_json, write_bytes, write_json  # noqa: E402
from qagen.plumbing.schema import TEMPORAL_QTYPES  # noqa: E402

# The TrainConfig fields this benchmark exposes (help and defaults: TrainConfig's, but the sample).
TRAIN_FIELDS = (
    "features", "model", "max_episodes", "epochs", "batch_size", "lr", "tied_qk_init", "match_loss",
    "questions_per_type", "questions_per_qtype", "shuffle_examples", "length_group_batches", "threads",
    "device",
)  # fmt: skip
# The protocol's long summaries, and the temporal questions that show whether an arm learnt the
# questions it kept (the yes/no and either/or types would triple the eval time on this CPU).
EVAL_QTYPES = ("long_summary", *TEMPORAL_QTYPES)


def arm_commands(a, arm: str, seed: int, run: Path, holdout: Path) -> list[str]:
    """The ``qagen train`` / ``qagen eval`` lines that make one run by hand."""
    from qagen.train.options import train_command

    ev = (
        f"qagen eval {run} --out {run / 'eval'} --splits valid_seen,valid_unseen "
        f"--max-episodes {a.eval_other} --with-held-out --qtypes {','.join(a.eval_qtypes)} "
        f"--threads {a.threads}"
        + (f" --holdout-set {seed}" if arm == "reference" else "")
    )
    return [train_command(arm_config(a, arm, seed, run, holdout)), ev]


def arm_config(a, arm: str, seed: int, run: Path, holdout: Path):
    from qagen.train.config import TrainConfig

    return TrainConfig(
        release=a.release,
        out=str(run),
        replay=a.replay,
        seed=seed,
        holdout_set=None if arm == "reference" else seed,
        holdout_qa="keep" if arm == "reference" else arm,
        holdout_file=str(holdout),
        progress=a.progress,
        **{f: getattr(a, f) for f in TRAIN_FIELDS},
    )


def run_arm(a, arm: str, seed: int, run: Path, holdout: Path) -> dict:
    from qagen.train.evaluate import evaluate
    from qagen.train.trainer import train

    done = run / "bench.json"  # written last
    if done.exists():
        return read_json(done)
    cfg = arm_config(a, arm, seed, run, holdout)
    t0 = time.perf_counter()
    res = train(cfg, resume=(run / "checkpoints" / "last.json").exists())  # an interrupted run resumes
    t1 = time.perf_counter()
    ev = evaluate(
        run,
        run / "eval",
        splits=("valid_seen", "valid_unseen"),
        max_episodes=a.eval_other,
        qtypes=a.eval_qtypes,
        holdout_set=seed,
        with_held_out=True,
        threads=a.threads,
        progress=a.progress,
    )
    t2 = time.perf_counter()
    out = {
        "arm": arm,
        "seed": seed,
        "train_seconds": round(t1 - t0, 1),
        "eval_seconds": round(t2 - t1, 1),
        "episodes": res["episodes"],
        "holdout_train_episodes": res.get("holdout_train_episodes"),
        "examples_per_epoch": res["examples_per_epoch"],
        "final_loss": res["history"][-1]["loss"],
        "zero_shot": ev["zero_shot"],
        "commands": arm_commands(a, arm, seed, run, holdout),
    }
    write_json(done, out)
    return out


def parse_args(argv: list[str] | None) -> tuple[argparse.ArgumentParser, argparse.Namespace]:
    """The parser (its ``error`` reports the holdout's problems too) and the checked arguments."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    from qagen.train.options import add_arguments

    ap.add_argument("--release", default="releases/v4")
    ap.add_argument("--replay", required=True, help="replay tables (states, episodes) for symbolic features")
    ap.add_argument("--out", default="build/zero-shot")
    ap.add_argument("--seeds", default="0,1,2", help="seed s trains with seed s on holdout set s")
    ap.add_argument("--arms", default=",".join(ARMS))
    ap.add_argument("--holdout-seed", type=int, default=0, help="seed of make_holdout's set draw")
    ap.add_argument("--holdout-file", help="use this holdout file instead of drawing the sets")
    ap.add_argument("--eval-other", type=int, default=20, help="other episodes scored per split (seeded)")
    ap.add_argument("--eval-qtypes", default=",".join(EVAL_QTYPES), help="qtypes scored (with long_summary)")
    ap.add_argument("--progress", action="store_true", help="tqdm bars per epoch")
    ap.add_argument("--report-only", action="store_true",
                    help="train nothing: the report from the runs already finished under --out")
    # 1 thread, not 2: two intra-op threads on the shared 2-core machine ran ~10x slower
    add_arguments(ap, TRAIN_FIELDS, {"max_episodes": 300, "threads": 1})
    a = ap.parse_args(argv)
    a.eval_qtypes = tuple(q for q in a.eval_qtypes.split(",") if q)
    if "long_summary" not in a.eval_qtypes:
        ap.error("--eval-qtypes: must include long_summary")
    arms = [x for x in a.arms.split(",") if x]
    bad = sorted(set(arms) - set(ARMS))
    if bad:
        ap.error(f"--arms: unknown {', '.join(bad)} (choose from {', '.join(ARMS)})")
    return ap, a


def protocol_md(a: argparse.Namespace, hpath: Path, same: bool) -> list[str]:
    """The report's title and the paragraph of its protocol."""
    return [
        f"# Zero-shot transfer: {a.model} T5, {a.features} frames, {a.release}",
        "",
        f"{a.max_episodes or 'all'} train episodes (seeded sample), {a.epochs} epochs, "
        f"{a.questions_per_type} question(s) of each type"
        + (f" (per type: {a.questions_per_qtype})" if a.questions_per_qtype else "")
        + " + both summaries per episode per epoch, "
        f"lr {a.lr}, batch {a.batch_size}"
        + (f", encoder queries starting as its keys × {a.tied_qk_init:g}" if a.tied_qk_init else "")
        + (f", match loss × {a.match_loss:g}" if a.match_loss else "")
        + (", examples shuffled across episodes" if a.shuffle_examples else "")
        + (f", length-grouped in runs of {a.length_group_batches} batches" if a.length_group_batches else "")
        + f"; holdout sets from `{hpath}` ("
        + (f"copied from {a.holdout_file}" if a.holdout_file else f"make_holdout seed {a.holdout_seed}")
        + ("; the same as the release's holdout.json" if same else "")
        + ").",
        "",
    ]


def seed_runs(a: argparse.Namespace, arms, seed: int, out: Path, hpath: Path) -> dict[str, dict]:
    """Each arm's run of one seed: trained now, or read back under --report-only (the runs done)."""
    runs = {}
    for arm in arms:
        t = time.perf_counter()
        if a.report_only:
            done = out / f"seed{seed}" / arm / "bench.json"
            if done.exists():
                runs[arm] = read_json(done)
            continue
        runs[arm] = run_arm(a, arm, seed, out / f"seed{seed}" / arm, hpath)
        print(f"seed {seed} {arm}: {time.perf_counter() - t:.0f} s "
              f"(train {runs[arm]['train_seconds']} s, eval {runs[arm]['eval_seconds']} s)", flush=True)
    return runs


def main(argv: list[str] | None = None) -> int:
    ap, a = parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",") if s]
    arms = [x for x in a.arms.split(",") if x]

    from qagen.release.holdout import make_holdout

    out = Path(a.out)
    holdout = read_json(a.holdout_file) if a.holdout_file else make_holdout(a.release, a.holdout_seed)
    hpath = out / "holdout.json"
    if hpath.exists() and read_json(hpath) != holdout:
        ap.error(f"{hpath}: differs from this run's holdout sets; use another --out")
    write_json(hpath, holdout)
    if any(s >= len(holdout["sets"]) for s in seeds):
        ap.error(f"--seeds: the holdout has sets 0..{len(holdout['sets']) - 1}")
    committed = Path(a.release) / "holdout.json"
    same = committed.exists() and read_json(committed) == holdout
    t0 = time.perf_counter()
    report: dict = {"args": vars(a), "holdout_file": str(hpath), "release_holdout_is_the_same": same,
                    "seeds": {}}
    md = protocol_md(a, hpath, same)
    by_seed: dict[int, dict[str, dict]] = {}
    for seed in seeds:
        runs = seed_runs(a, arms, seed, out, hpath)
        if not runs:
            continue
        by_seed[seed] = runs
        d = deltas(runs)
        report["seeds"][str(seed)] = {"runs": runs, "recall_deltas": d}
        md += seed_md(seed, runs, d, holdout["sets"][seed]["types"])
        write_json(out / "report.json", report)
        write_bytes(out / "report.md", "\n".join(md).encode())
    report["summary"] = summarize(by_seed)
    md[4:4] = summary_table(report["summary"])  # after the title and the protocol's paragraph
    report["wall_seconds"] = round(time.perf_counter() - t0, 1)
    md.append(f"Wall time of this invocation: {report['wall_seconds']} s (runs already done are not redone).")
    write_json(out / "report.json", report)
    write_bytes(out / "report.md", "\n".join(md).encode())
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
