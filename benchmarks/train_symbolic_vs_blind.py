"""The evidence experiment: blind vs scene vs symbolic frames, tiny T5, CPU.

Three arms with the same seed, the same seeded sample of train episodes, the same model and
the same number of optimizer steps; only the frames differ:

- ``blind``: the same zero frame for every episode (no perception; the paper's ablation);
- ``scene``: one frame with the episode's room type and scene id, nothing of the episode —
  what the place alone answers;
- ``symbolic``: what the robot saw and did (perfect perception): per state the visible types,
  the action and its targets. By default a 1×1 multi-hot through the paper's bridge
  (``--symbolic-frames multihot``, the ``symbolic`` features); ``tokens`` writes the same
  content as words embedded like the question's (``symbolic_tokens``), 2–3× slower per step
  and, up to ~1,400 steps, no faster to learn (``docs/train-results.md``).

Every epoch's checkpoint of every arm is scored on the same seeded sample of episodes of each
evaluation split, which gives the learning curves (``<out>/learning-curves.png``: accuracy per
category against optimizer steps, one line per arm, one panel per split and category); the
last epoch's scores are the result. The symbolic model must beat the blind one clearly on the
object and action questions (else the frames would not be reaching the answers); its lead over
the scene arm is what the episode adds beyond the place (the targets: +15 points on object,
+10 on action questions, on every split and seed).

    python benchmarks/train_symbolic_vs_blind.py --release releases/v3 --replay build/release-replay \\
        --out build/bench-train            # --symbolic-frames tokens: the words representation

Writes ``<out>/seed-<s>/<arm>/`` (runs + per-epoch evals), ``<out>/report.md`` /
``report.json`` (the tables, the curves, the commands, wall seconds) and the PNG; exits 1
when symbolic does not lead blind by ``--margin`` (or, with ``--require-scene-margins``, scene
by the target margins) on some split and seed.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from qagen.plumbing.fileio import write_bytes, write_json  # noqa: E402
from qagen.plumbing.schema import CATEGORY  # noqa: E402

DEFAULT_QTYPES = [q for q, c in CATEGORY.items() if c in ("object", "action")]
ARMS = ("blind", "scene", "symbolic")
SYMBOLIC_FRAMES = {"tokens": "symbolic_tokens", "multihot": "symbolic"}
COLUMN = {"valid_seen": "seen", "valid_unseen": "unseen"}
SCENE_MARGINS = {"object": 15.0, "action": 10.0}  # symbolic over scene, points
CATEGORIES = ("object", "action")


def _lead(a: dict, b: dict) -> dict[str, float]:
    return {
        c: round(100 * (a[f"category:{c}"]["accuracy"] - b[f"category:{c}"]["accuracy"]), 1)
        for c in CATEGORIES
        if f"category:{c}" in a and f"category:{c}" in b
    }


def plot_curves(curves: dict, splits, path: Path) -> None:
    """``curves[seed][arm]`` = [{"step", "scores": {split: scores}}]: one panel per (split,
    category), one line per arm (the mean over seeds; each seed faint)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"blind": "tab:gray", "scene": "tab:orange", "symbolic": "tab:blue"}
    fig, axes = plt.subplots(
        len(splits), len(CATEGORIES), figsize=(4.2 * len(CATEGORIES), 3.2 * len(splits)), squeeze=False
    )
    for i, s in enumerate(splits):
        for j, c in enumerate(CATEGORIES):
            ax = axes[i][j]
            arms = sorted({a for per in curves.values() for a in per}, key=ARMS.index)
            for arm in arms:
                runs = [per[arm] for per in curves.values() if arm in per]
                ys_all = []
                for run in runs:
                    xs = [p["step"] for p in run]
                    ys = [100 * p["scores"][s].get(f"category:{c}", {}).get("accuracy", float("nan"))
                          for p in run]
                    ys_all.append(ys)
                    if len(runs) > 1:
                        ax.plot(xs, ys, color=colors.get(arm), alpha=0.25, linewidth=1)
                n = min(len(y) for y in ys_all)
                mean = [sum(y[k] for y in ys_all) / len(ys_all) for k in range(n)]
                ax.plot([p["step"] for p in runs[0][:n]], mean, color=colors.get(arm), marker="o", label=arm)
            ax.axhline(50, color="black", linewidth=0.5, linestyle=":")
            ax.set_title(f"{c} questions, {s}")
            ax.set_xlabel("optimizer step")
            ax.set_ylabel("exact match %")
            ax.set_ylim(0, 100)
            ax.grid(alpha=0.3)
            if i == 0 and j == 0:
                ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--release", required=True)
    ap.add_argument("--replay", required=True)
    ap.add_argument("--out", default="build/bench-train")
    ap.add_argument("--arms", default=",".join(ARMS), help="comma-separated, of: " + ", ".join(ARMS))
    ap.add_argument(
        "--symbolic-frames",
        choices=sorted(SYMBOLIC_FRAMES),
        default="multihot",
        help="the symbolic arm's representation: words embedded like the question's, "
        "or the bridge's multi-hot",
    )
    ap.add_argument("--splits", default="valid_seen,valid_unseen", help="evaluation splits")
    ap.add_argument("--episodes", type=int, default=300, help="train episodes (seeded sample)")
    ap.add_argument(
        "--eval-episodes", type=int, default=100, help="episodes scored per split (seeded sample)"
    )
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--questions-per-type", type=int, default=10, help="per episode per epoch")
    ap.add_argument("--questions", choices=("static", "online"), default="static")
    ap.add_argument("--seeds", default="0,1", help="comma-separated; each seed is a full set of arms")
    # 1, not 2: on a shared 2-core machine two intra-op threads oversubscribe the cores and ran
    # ~10x slower (about 1 batch/s against 5-12) while other jobs were running.
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--qtypes", default=",".join(DEFAULT_QTYPES), help="qtypes scored ('all' for every one)")
    ap.add_argument(
        "--train-qtypes",
        default="scored",
        help="qtypes trained on: 'scored' (the --qtypes), 'all', or a comma-separated list",
    )
    ap.add_argument(
        "--margin", type=float, default=10.0, help="points symbolic must lead blind by (object, action)"
    )
    ap.add_argument(
        "--require-scene-margins",
        action="store_true",
        help="also fail unless symbolic leads scene by 15 (object) / 10 (action) points "
        "on every split and seed",
    )
    a = ap.parse_args(argv)

    from qagen.train.config import TrainConfig
    from qagen.train.evaluate import evaluate
    from qagen.train.metrics import markdown_table
    from qagen.train.trainer import train

    t_start = time.perf_counter()
    arms = [f for f in ARMS if f in a.arms.split(",")]
    seeds = [int(s) for s in a.seeds.split(",") if s]
    splits = tuple(s for s in a.splits.split(",") if s)
    qtypes = None if a.qtypes == "all" else tuple(q for q in a.qtypes.split(",") if q)
    train_qtypes = {"scored": qtypes, "all": None}.get(
        a.train_qtypes, tuple(q for q in a.train_qtypes.split(",") if q)
    )
    out = Path(a.out)
    report: dict = {"args": vars(a), "runs": {}, "curves": {}}
    for seed in seeds:
        for arm in arms:
            feat = SYMBOLIC_FRAMES[a.symbolic_frames] if arm == "symbolic" else arm
            run = out / f"seed-{seed}" / arm
            cfg = TrainConfig(
                release=a.release,
                out=str(run),
                replay=a.replay,
                features=feat,
                model="tiny",
                epochs=a.epochs,
                batch_size=a.batch_size,
                lr=a.lr,
                seed=seed,
                max_episodes=a.episodes,
                questions=a.questions,
                questions_per_type=a.questions_per_type,
                train_qtypes=train_qtypes,
                threads=a.threads,
                progress=False,
            )
            curve: list[dict] = []
            eval_s = [0.0]

            def score(epoch: int, checkpoint: Path, run=run, curve=curve, eval_s=eval_s) -> None:
                t = time.perf_counter()
                ev = evaluate(
                    checkpoint,
                    run / "eval" / f"epoch-{epoch:04d}",
                    splits=splits,
                    max_episodes=a.eval_episodes,
                    qtypes=qtypes,
                    threads=a.threads,
                    progress=False,
                )
                curve.append({"epoch": epoch, "scores": {s: ev["scores"][COLUMN[s]] for s in splits}})
                eval_s[0] += time.perf_counter() - t

            t0 = time.perf_counter()
            res = train(cfg, on_epoch=score)
            wall = time.perf_counter() - t0
            steps = -(-res["examples_per_epoch"] // a.batch_size)  # every epoch has the same count
            for p in curve:
                p["step"] = p["epoch"] * steps
            report["curves"].setdefault(str(seed), {})[arm] = [
                {"epoch": p["epoch"], "step": p["step"], "scores": p["scores"]} for p in curve
            ]
            report["runs"].setdefault(str(seed), {})[arm] = {
                "features": feat,
                "train_seconds": round(wall - eval_s[0], 1),
                "eval_seconds": round(eval_s[0], 1),
                "steps": steps * a.epochs,
                "episodes": res["episodes"],
                "examples_per_epoch": res["examples_per_epoch"],
                "final_loss": res["history"][-1]["loss"],
                "scores": curve[-1]["scores"],
                "train_cmd": (
                    f"qagen train --release {a.release} --replay {a.replay} --features {feat} --model tiny "
                    f"--max-episodes {a.episodes} --epochs {a.epochs} --batch-size {a.batch_size} "
                    f"--lr {a.lr} --questions {a.questions} --questions-per-type {a.questions_per_type} "
                    f"--seed {seed} --threads {a.threads}"
                    + (f" --train-qtypes {','.join(train_qtypes)}" if train_qtypes else "")
                    + f" --out {run}"
                ),
                "eval_cmd": (
                    f"qagen eval {run} --out {run / 'eval'} --splits {','.join(splits)} "
                    f"--max-episodes {a.eval_episodes} --threads {a.threads}"
                    + (f" --qtypes {','.join(qtypes)}" if qtypes else "")
                ),
            }
            r = report["runs"][str(seed)][arm]
            print(
                f"seed {seed} {arm}: {r['steps']} steps, train {r['train_seconds']} s, "
                f"eval {r['eval_seconds']} s; "
                + "; ".join(
                    f"{s} "
                    + ", ".join(
                        f"{c} {100 * r['scores'][s][f'category:{c}']['accuracy']:.1f}"
                        for c in CATEGORIES
                        if f"category:{c}" in r["scores"][s]
                    )
                    for s in splits
                ),
                flush=True,
            )
    leads: dict = {}
    for seed, runs in report["runs"].items():
        for s in splits:
            sc = {f: runs[f]["scores"][s] for f in arms}
            if "symbolic" in sc and "blind" in sc:
                leads.setdefault("symbolic_over_blind", {}).setdefault(seed, {})[s] = _lead(
                    sc["symbolic"], sc["blind"]
                )
            if "symbolic" in sc and "scene" in sc:
                leads.setdefault("symbolic_over_scene", {}).setdefault(seed, {})[s] = _lead(
                    sc["symbolic"], sc["scene"]
                )
    report["lead_points"] = leads
    blind_ok = all(
        len(v) == 2 and all(x >= a.margin for x in v.values())
        for per_seed in leads.get("symbolic_over_blind", {}).values()
        for v in per_seed.values()
    )
    scene_ok = all(
        all(v.get(c, -1e9) >= m for c, m in SCENE_MARGINS.items())
        for per_seed in leads.get("symbolic_over_scene", {}).values()
        for v in per_seed.values()
    )
    report["scene_margins_met"] = scene_ok if "symbolic_over_scene" in leads else None
    report["passed"] = blind_ok and (scene_ok or not a.require_scene_margins)
    png = out / "learning-curves.png"
    plot_curves(report["curves"], splits, png)
    report["wall_seconds"] = round(time.perf_counter() - t_start, 1)
    md = [
        f"# tiny T5: {' / '.join(arms)} frames (symbolic as {a.symbolic_frames}; "
        f"{a.eval_episodes} episodes per split; seeds {', '.join(map(str, seeds))})",
        "",
        f"Learning curves: `{png}`. Wall time of the whole benchmark: {report['wall_seconds']:.0f} s.",
        "",
    ]
    for seed, runs in report["runs"].items():
        for s in splits:
            md += [
                markdown_table(
                    {f: runs[f]["scores"][s] for f in arms},
                    columns=arms,
                    title=f"Seed {seed}: exact-match accuracy on {s}",
                ),
                "",
            ]
        for feat, r in runs.items():
            md += [
                f"- seed {seed}, {feat}: {r['steps']} steps, train {r['train_seconds']} s ({r['episodes']} "
                f"episodes, {r['examples_per_epoch']} examples/epoch, final loss {r['final_loss']:.3f}), "
                f"eval {r['eval_seconds']} s ({a.epochs} checkpoints)",
                "",
                "  ```",
                f"  {r['train_cmd']}",
                f"  {r['eval_cmd']}",
                "  ```",
            ]
        md.append("")
    for name, per_seed in leads.items():
        need = (
            f"needed: {a.margin:+.1f}"
            if name == "symbolic_over_blind"
            else "target: " + ", ".join(f"{c} {m:+.0f}" for c, m in SCENE_MARGINS.items())
        )
        for seed, per_split in per_seed.items():
            md.append(
                f"Lead, {name.replace('_', ' ')}, seed {seed} (points): "
                + "; ".join(
                    f"{s}: " + ", ".join(f"{c} {v:+.1f}" for c, v in ld.items())
                    for s, ld in per_split.items()
                )
                + f" ({need})"
            )
    md.append("")
    write_json(out / "report.json", report)
    write_bytes(out / "report.md", "\n".join(md).encode())
    print("\n".join(md))
    return 0 if report["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
