"""The evidence experiment: blind vs scene vs symbolic frames, tiny T5, CPU.

Three arms with the same seed, the same seeded sample of train episodes, the same model, the
same examples and the same number of optimizer steps; only the frames differ:

- ``blind``: the same zero frame for every episode (no perception; the paper's ablation);
- ``scene``: one frame with the episode's room type and scene id, nothing of the episode —
  what the place alone answers;
- ``symbolic``: what the robot saw and did (perfect perception): the visible types and the
  action targets. By default written as words and embedded like the question's
  (``--symbolic-frames tokens``, the ``symbolic_tokens`` features, a representation chosen
  for symbolic frames); ``multihot`` is the 1×1 multi-hot through the paper's bridge (the
  ``symbolic`` features), which stays at chance at this scale (``docs/train-results.md``).

The default protocol (``docs/train-results.md`` has the runs that chose it): 300 train
episodes, 6 questions of each object and action type and 2 of each temporal type per episode
per epoch, batches shuffled across episodes (each run of 8 batches then ordered by episode
length, so the episode texts pad to about their own length), lr 2e-3, 8 epochs (about 2,600
steps), and the encoder's query projections starting equal to its key projections
(``tied_qk_init``), in every arm. The seeds run side by side (``--jobs``, one torch thread
each): 20-26 minutes on the 2-core machine.

Every ``--eval-every``-th epoch's checkpoint of every arm (and the last) is scored on the same
seeded sample of episodes of each evaluation split, which gives the learning curves
(``<out>/learning-curves.png``: accuracy per category against optimizer steps, one line per
arm, one panel per split and category); the last epoch's scores are the result, and the last
epoch alone is scored on the temporal types too, reported beside the text-only baselines of
the release's ``audit.json``. The symbolic model must beat the blind one clearly on the
object and action questions (else the frames would not be reaching the answers); its lead over
the scene arm is what the episode adds beyond the place (the targets: +15 points on object,
+10 on action questions, on every split and seed). The report also gives the scene and blind
arms' best yes/no accuracy: a corpus whose yes/no answers follow from the place or the
question would let them pass 0.60.

    python benchmarks/train_symbolic_vs_blind.py --release releases/v4 --replay build/release-replay \\
        --out build/bench-train --require-scene-margins

``--extended FOLDER`` (a folder of the extended config, ``qagen build --config extended``'s
``<out>/extended``) trains every arm on its rows too (``--extended-per-type`` of each of its six
types per episode per epoch), gives the symbolic arm's text each object instance at its first
sight and the heat / cool / clean plan steps (``--no-extended-frames``: the nine's text), and
reports every extended type at the last epoch for the three arms, with the symbolic arm's margins
over blind and scene per type (``docs/train-results.md``, "The extended types").

Writes ``<out>/seed-<s>/<arm>/`` (runs, their ``config.json`` with every training setting, and
per-epoch evals), ``<out>/report.md`` / ``report.json`` (the tables, the curves, wall seconds)
and the PNG; exits 1 when symbolic does not lead blind by ``--margin`` (or, with
``--require-scene-margins``, scene by the target margins) on some split and seed.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.train_report import (  # noqa: E402
    ARMS,
    CATEGORIES,
    TEMPORAL_QTYPES,
    audit_baselines,
    extended_leads,
    judge,
    markdown,
    plot_curves,
)
from qagen.plumbing.fileio import read_json, write_bytes, write_json  # noqa: E402
from qagen.plumbing.schema import CATEGORY  # noqa: E402

DEFAULT_QTYPES = [q for q, c in CATEGORY.items() if c in ("object", "action")]
COLUMN = {"valid_seen": "seen", "valid_unseen": "unseen"}


# The TrainConfig fields this benchmark exposes: their help and defaults are TrainConfig's (the
# protocol that learns), except the train sample's size.
TRAIN_FIELDS = (
    "max_episodes", "epochs", "batch_size", "lr", "warmup_steps", "tied_qk_init", "match_loss",
    "questions_per_type", "questions_per_qtype", "shuffle_examples", "length_group_batches", "questions",
    "threads", "extended", "extended_per_type", "max_frame_tokens",
)  # fmt: skip
BENCH_DEFAULTS = {"max_episodes": 300, "threads": 1}


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    from qagen.train.options import add_arguments

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--release", required=True)
    ap.add_argument("--replay", required=True)
    ap.add_argument("--out", default="build/bench-train")
    ap.add_argument("--arms", default=",".join(ARMS), help="comma-separated, of: " + ", ".join(ARMS))
    ap.add_argument("--splits", default="valid_seen,valid_unseen", help="evaluation splits")
    ap.add_argument(
        "--eval-episodes", type=int, default=100,
        help="episodes scored per split (seeded sample; 0: every episode)",
    )  # fmt: skip
    ap.add_argument("--eval-every", type=int, default=2, help="score every N-th epoch (and the last)")
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated; each seed is a full set of arms")
    ap.add_argument(
        "--cpu-capabilities",
        default="",
        help="comma-separated ATEN_CPU_CAPABILITY values (default, avx2, avx512, ...): every seed "
        "runs under each, in its own worker; empty: the machine's best, unset",
    )
    ap.add_argument(
        "--jobs", type=int, default=2, help="runs trained side by side, one process (and thread) each"
    )
    ap.add_argument("--qtypes", default=",".join(DEFAULT_QTYPES), help="qtypes scored ('all' for every one)")
    ap.add_argument(
        "--train-qtypes",
        default="scored",
        help="qtypes trained on: 'scored' (the --qtypes, plus the temporal types --questions-per-qtype "
        "names), 'all', or a comma-separated list",
    )
    ap.add_argument(
        "--margin", type=float, default=10.0, help="points symbolic must lead blind by (object, action)"
    )
    ap.add_argument(
        "--require-scene-margins",
        action="store_true",
        help="also fail unless symbolic leads scene by 15 (object) / 10 (action) points "
        "in every run",
    )
    ap.add_argument(
        "--report-only",
        action="store_true",
        help="train nothing: rebuild the report and the curves from <out>/<run>/result.json",
    )
    ap.add_argument(
        "--extended-frames",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="with --extended: the symbolic arm's text names each object instance at its first sight, "
        "numbered, and the heat / cool / clean plan steps (frame_instances, frame_plan_steps)",
    )
    ap.add_argument("--worker", default="", help=argparse.SUPPRESS)  # one run (its key), for the workers
    # 1 thread, not 2: on a shared 2-core machine two intra-op threads oversubscribe the cores and ran
    # ~10x slower (about 1 batch/s against 5-12) while other jobs were running.
    add_arguments(ap, TRAIN_FIELDS, BENCH_DEFAULTS)
    return ap.parse_args(argv)


def run_keys(a: argparse.Namespace) -> list[str]:
    """One key per run: the seed, or ``<seed>-<capability>`` under --cpu-capabilities."""
    seeds = [int(x) for x in a.seeds.split(",") if x.strip()]
    caps = [c.strip() for c in a.cpu_capabilities.split(",") if c.strip()]
    return [f"{s}-{c}" for s in seeds for c in caps] if caps else [str(s) for s in seeds]


def parse_key(key: str) -> tuple[int, str | None]:
    seed, _, cap = key.partition("-")
    return int(seed), cap or None


def _train_qtypes(a: argparse.Namespace, qtypes, temporal) -> tuple[str, ...] | None:
    if a.train_qtypes == "scored":
        return None if qtypes is None else (*qtypes, *(q for q in temporal if q not in qtypes))
    if a.train_qtypes == "all":
        return None
    return tuple(q for q in a.train_qtypes.split(",") if q)


def arm_config(a: argparse.Namespace, arm: str, seed: int, run: Path):
    """The arm's TrainConfig: TrainConfig's defaults (the symbolic arm's features included) but
    for the fields the benchmark exposes and the arm's frames."""
    from qagen.train.config import TrainConfig

    qtypes = None if a.qtypes == "all" else tuple(q for q in a.qtypes.split(",") if q)
    temporal = tuple(q for q in TEMPORAL_QTYPES if (a.questions_per_qtype or {}).get(q, 0) > 0)
    kw = {f: getattr(a, f) for f in TRAIN_FIELDS}
    if arm != "symbolic":
        kw["features"] = arm
    elif a.extended and a.extended_frames:  # what counting and the heat / cool / clean steps need
        kw["frame_instances"] = kw["frame_plan_steps"] = True
    return TrainConfig(
        release=a.release, out=str(run), replay=a.replay, seed=seed, progress=False,
        train_qtypes=_train_qtypes(a, qtypes, temporal if qtypes is not None else ()), **kw,
    )  # fmt: skip


def _scorer(a: argparse.Namespace, run: Path, curve: list, eval_s: list, splits, qtypes, temporal):
    """The trainer's ``on_epoch``: score every ``--eval-every``-th epoch's checkpoint (and the
    last, on the temporal and extended types too) into ``curve``, adding its seconds to
    ``eval_s[0]``."""
    from qagen.train.evaluate import evaluate

    def score(epoch: int, checkpoint: Path) -> None:
        last = epoch == a.epochs
        if epoch % max(a.eval_every, 1) and not last:
            return
        t = time.perf_counter()
        ev = evaluate(
            checkpoint,
            run / "eval" / f"epoch-{epoch:04d}",
            splits=splits,
            max_episodes=a.eval_episodes or None,
            qtypes=(*qtypes, *temporal) if last and qtypes is not None else qtypes,
            threads=a.threads,
            progress=False,
            extended=last,  # the extended types at the last epoch, as the temporal ones
        )
        h = read_json(checkpoint / "checkpoint.json")["history"]
        step = sum(e.get("steps", -(-e["examples"] // a.batch_size)) for e in h)
        point = {"epoch": epoch, "step": step, "scores": {s: ev["scores"][COLUMN[s]] for s in splits}}
        if "extended" in ev:
            point["extended"] = {s: ev["extended"]["scores"].get(COLUMN[s], {}) for s in splits}
            # the folder's audit baselines (best text-only, best room), {} without its audit.json
            point["extended_baselines"] = {s: ev["extended"]["baselines"].get(COLUMN[s], {})
                                           for s in splits}
        curve.append(point)
        eval_s[0] += time.perf_counter() - t

    return score


def _print_run(key: str, arm: str, r: dict, splits) -> None:
    """One line per trained arm: steps, seconds, and each split's accuracy per category."""
    print(
        f"run {key} {arm}: {r['steps']} steps, train {r['train_seconds']} s, "
        f"eval {r['eval_seconds']} s; "
        + "; ".join(
            f"{s} "
            + ", ".join(
                f"{c} {100 * r['scores'][s][f'category:{c}']['accuracy']:.1f}"
                for c in (*CATEGORIES, "temporal")
                if f"category:{c}" in r["scores"][s]
            )
            for s in splits
        ),
        flush=True,
    )


def run_one(a: argparse.Namespace, key: str) -> dict:
    """Train and score every arm of one run: {"runs": {arm: ...}, "curves": {arm: [...]}}."""
    from qagen.train.options import train_command
    from qagen.train.trainer import train

    seed, cap = parse_key(key)
    arms = [f for f in ARMS if f in a.arms.split(",")]
    splits = tuple(s for s in a.splits.split(",") if s)
    qtypes = None if a.qtypes == "all" else tuple(q for q in a.qtypes.split(",") if q)
    temporal = tuple(q for q in TEMPORAL_QTYPES if (a.questions_per_qtype or {}).get(q, 0) > 0)
    temporal = temporal if qtypes is not None else ()
    out = Path(a.out)
    result: dict = {"runs": {}, "curves": {}, "cpu_capability": cap}
    for arm in arms:
        run = out / f"seed-{key}" / arm
        cfg = arm_config(a, arm, seed, run)
        curve: list[dict] = []
        eval_s = [0.0]

        score = _scorer(a, run, curve, eval_s, splits, qtypes, temporal)
        t0 = time.perf_counter()
        res = train(cfg, on_epoch=score)
        wall = time.perf_counter() - t0
        result["curves"][arm] = curve
        result["runs"][arm] = {
            "features": cfg.features,
            "train_seconds": round(wall - eval_s[0], 1),
            "eval_seconds": round(eval_s[0], 1),
            "steps": curve[-1]["step"],
            "episodes": res["episodes"],
            "examples_per_epoch": res["examples_per_epoch"],
            "final_loss": res["history"][-1]["loss"],
            "scores": curve[-1]["scores"],
            **({"extended_scores": curve[-1]["extended"],
                "extended_baselines": curve[-1]["extended_baselines"]} if "extended" in curve[-1] else {}),
            "config": str(run / "config.json"),
            "train_cmd": (f"ATEN_CPU_CAPABILITY={cap} " if cap else "") + train_command(cfg),
            "eval_cmd": (
                f"qagen eval {run} --out {run / 'eval'} --splits {','.join(splits)} "
                + (f"--max-episodes {a.eval_episodes} " if a.eval_episodes else "")
                + f"--threads {a.threads}"
                + (f" --qtypes {','.join((*qtypes, *temporal))}" if qtypes else "")
            ),
        }
        _print_run(key, arm, result["runs"][arm], splits)
    return result


def run_all(a: argparse.Namespace, argv: list[str], keys: list[str]) -> dict[str, dict]:
    """Every run's result: in this process, or in worker processes of this script, ``--jobs`` at
    a time (always workers under --cpu-capabilities: torch reads ATEN_CPU_CAPABILITY when it
    loads); each is written to ``<out>/seed-<key>/result.json`` (which ``--report-only`` reads)."""
    out = Path(a.out)
    if a.report_only:
        return {k: read_json(out / f"seed-{k}" / "result.json") for k in keys}
    caps = any(parse_key(k)[1] for k in keys)
    if not caps and (a.jobs <= 1 or len(keys) <= 1):
        results = {}
        for k in keys:
            results[k] = run_one(a, k)
            write_json(out / f"seed-{k}" / "result.json", results[k])
        return results
    pending, running, results = list(keys), [], {}
    while pending or running:
        while pending and len(running) < max(a.jobs, 1):
            k = pending.pop(0)
            env = {**os.environ, "OMP_NUM_THREADS": str(a.threads or 1)}
            cap = parse_key(k)[1]
            if cap:
                env["ATEN_CPU_CAPABILITY"] = cap
            (out / f"seed-{k}").mkdir(parents=True, exist_ok=True)
            log = open(out / f"seed-{k}" / "log.txt", "w")  # noqa: SIM115 (closed below)
            cmd = [sys.executable, str(Path(__file__).resolve()), *argv, "--worker", k]
            running.append((k, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env), log))
        time.sleep(0.5)
        for item in list(running):
            k, proc, log = item
            if proc.poll() is None:
                continue
            running.remove(item)
            log.close()
            text = (out / f"seed-{k}" / "log.txt").read_text()
            print(text, end="", flush=True)
            if proc.returncode != 0:
                for _, p, _ in running:
                    p.terminate()
                raise RuntimeError(f"run {k}: worker exited {proc.returncode} (log: {out}/seed-{k}/log.txt)")
            results[k] = read_json(out / f"seed-{k}" / "result.json")
    return {k: results[k] for k in keys}




def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    a = parse_args(argv)
    t_start = time.perf_counter()
    arms = [f for f in ARMS if f in a.arms.split(",")]
    keys = run_keys(a)
    splits = tuple(s for s in a.splits.split(",") if s)
    out = Path(a.out)
    if a.worker:
        write_json(out / f"seed-{a.worker}" / "result.json", run_one(a, a.worker))
        return 0
    report: dict = {"args": vars(a), "runs": {}, "curves": {}}
    for key, res in run_all(a, argv, keys).items():
        report["runs"][key] = res["runs"]
        report["curves"][key] = res["curves"]
    judge(report, a, arms, splits)
    png = out / "learning-curves.png"
    plot_curves(report["curves"], splits, png)
    report["wall_seconds"] = None if a.report_only else round(time.perf_counter() - t_start, 1)
    temporal = [
        q for q in TEMPORAL_QTYPES
        if any(q in r["scores"][s] for runs in report["runs"].values() for r in runs.values() for s in splits)
    ]
    report["temporal_baselines"] = audit_baselines(a.release, temporal, splits)
    report["extended_leads"] = extended_leads(report["runs"], arms, splits)
    md = markdown(report, a, arms, keys, splits, png, temporal)
    write_json(out / "report.json", report)
    write_bytes(out / "report.md", "\n".join(md).encode())
    print("\n".join(md))
    return 0 if report["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
