"""The evidence experiment: blind vs scene vs symbolic frames, tiny T5, CPU.

Three arms with the same seed, the same seeded sample of train episodes, the same model and
the same number of epochs; only the frames differ:

- ``blind``: the same zero frame for every episode (no perception; the paper's ablation);
- ``scene``: one frame with the episode's room type and scene id, nothing of the episode —
  what the place alone answers;
- ``symbolic``: per state the visible types, the action and its targets (perfect perception).

Each arm is scored on the same seeded sample of episodes of each evaluation split. The
symbolic model must beat the blind one clearly on the object and action questions (else the
frames would not be reaching the answers); its lead over the scene arm is what the episode
adds beyond the place (issue 14's targets: +15 points on object, +10 on action questions).

    python benchmarks/train_symbolic_vs_blind.py --release releases/v1 --replay build/replay \\
        --episodes 300 --epochs 3 --threads 1 --out build/bench-train

Writes ``<out>/<arm>/`` (runs + eval) and ``<out>/report.md`` / ``report.json`` (the tables,
the commands, wall seconds); exits 1 when symbolic does not lead blind by ``--margin`` (or,
with ``--require-scene-margins``, scene by the issue's margins).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from qagen.fileio import write_bytes, write_json  # noqa: E402
from qagen.schema import CATEGORY  # noqa: E402

DEFAULT_QTYPES = [q for q, c in CATEGORY.items() if c in ("object", "action")]
ARMS = ("blind", "scene", "symbolic")
COLUMN = {"valid_seen": "seen", "valid_unseen": "unseen"}
SCENE_MARGINS = {"object": 15.0, "action": 10.0}  # issue 14: symbolic over scene, points


def _lead(a: dict, b: dict) -> dict[str, float]:
    return {
        c: round(100 * (a[f"category:{c}"]["accuracy"] - b[f"category:{c}"]["accuracy"]), 1)
        for c in ("object", "action")
        if f"category:{c}" in a and f"category:{c}" in b
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--release", required=True)
    ap.add_argument("--replay", required=True)
    ap.add_argument("--out", default="build/bench-train")
    ap.add_argument("--arms", default=",".join(ARMS), help="comma-separated, of: " + ", ".join(ARMS))
    ap.add_argument("--splits", default="valid_seen,valid_unseen", help="evaluation splits")
    ap.add_argument("--episodes", type=int, default=300, help="train episodes (seeded sample)")
    ap.add_argument(
        "--eval-episodes", type=int, default=100, help="episodes scored per split (seeded sample)"
    )
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--questions-per-type", type=int, default=10, help="per episode per epoch")
    ap.add_argument("--seed", type=int, default=0)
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
        help="also fail unless symbolic leads scene by 15 (object) / 10 (action) points on every split",
    )
    a = ap.parse_args(argv)

    from qagen.train.config import TrainConfig
    from qagen.train.evaluate import evaluate
    from qagen.train.metrics import markdown_table
    from qagen.train.trainer import train

    arms = [f for f in ARMS if f in a.arms.split(",")]
    splits = tuple(s for s in a.splits.split(",") if s)
    qtypes = None if a.qtypes == "all" else tuple(q for q in a.qtypes.split(",") if q)
    train_qtypes = {"scored": qtypes, "all": None}.get(
        a.train_qtypes, tuple(q for q in a.train_qtypes.split(",") if q)
    )
    out = Path(a.out)
    report: dict = {"args": vars(a), "runs": {}}
    for feat in arms:
        cfg = TrainConfig(
            release=a.release,
            out=str(out / feat),
            replay=a.replay,
            features=feat,
            model="tiny",
            epochs=a.epochs,
            batch_size=a.batch_size,
            lr=a.lr,
            seed=a.seed,
            max_episodes=a.episodes,
            questions_per_type=a.questions_per_type,
            train_qtypes=train_qtypes,
            threads=a.threads,
        )
        t0 = time.perf_counter()
        res = train(cfg)
        t1 = time.perf_counter()
        ev = evaluate(
            cfg.out,
            out / feat / "eval",
            splits=splits,
            max_episodes=a.eval_episodes,
            qtypes=qtypes,
            threads=a.threads,
        )
        t2 = time.perf_counter()
        report["runs"][feat] = {
            "train_seconds": round(t1 - t0, 1),
            "eval_seconds": round(t2 - t1, 1),
            "episodes": res["episodes"],
            "examples_per_epoch": res["examples_per_epoch"],
            "final_loss": res["history"][-1]["loss"],
            "scores": {s: ev["scores"][COLUMN[s]] for s in splits},
            "train_cmd": (
                f"qagen train --release {a.release} --replay {a.replay} --features {feat} --model tiny "
                f"--max-episodes {a.episodes} --epochs {a.epochs} --batch-size {a.batch_size} "
                f"--lr {a.lr} --questions-per-type {a.questions_per_type} --seed {a.seed} "
                f"--threads {a.threads}"
                + (f" --train-qtypes {','.join(train_qtypes)}" if train_qtypes else "")
                + f" --out {out / feat}"
            ),
            "eval_cmd": (
                f"qagen eval {out / feat} --out {out / feat / 'eval'} --splits {','.join(splits)} "
                f"--max-episodes {a.eval_episodes} --threads {a.threads}"
                + (f" --qtypes {','.join(qtypes)}" if qtypes else "")
            ),
        }
    runs = report["runs"]
    leads: dict = {}
    for s in splits:
        sc = {f: runs[f]["scores"][s] for f in arms}
        if "symbolic" in sc and "blind" in sc:
            leads.setdefault("symbolic_over_blind", {})[s] = _lead(sc["symbolic"], sc["blind"])
        if "symbolic" in sc and "scene" in sc:
            leads.setdefault("symbolic_over_scene", {})[s] = _lead(sc["symbolic"], sc["scene"])
    report["lead_points"] = leads
    blind_ok = all(
        len(v) == 2 and all(x >= a.margin for x in v.values())
        for v in leads.get("symbolic_over_blind", {}).values()
    )
    scene_ok = all(
        all(v.get(c, -1e9) >= m for c, m in SCENE_MARGINS.items())
        for v in leads.get("symbolic_over_scene", {}).values()
    )
    report["scene_margins_met"] = scene_ok if "symbolic_over_scene" in leads else None
    report["passed"] = blind_ok and (scene_ok or not a.require_scene_margins)
    md = [f"# tiny T5: {' / '.join(arms)} frames ({a.eval_episodes} episodes per split)", ""]
    for s in splits:
        md += [
            markdown_table(
                {f: runs[f]["scores"][s] for f in arms}, columns=arms, title=f"Exact-match accuracy on {s}"
            ),
            "",
        ]
    for feat, r in runs.items():
        md += [
            f"- {feat}: train {r['train_seconds']} s ({r['episodes']} episodes, {r['examples_per_epoch']} "
            f"examples/epoch, final loss {r['final_loss']:.3f}), eval {r['eval_seconds']} s",
            "",
            "  ```",
            f"  {r['train_cmd']}",
            f"  {r['eval_cmd']}",
            "  ```",
        ]
    md.append("")
    for name, per_split in leads.items():
        need = (
            f"needed: {a.margin:+.1f}"
            if name == "symbolic_over_blind"
            else "target: " + ", ".join(f"{c} {m:+.0f}" for c, m in SCENE_MARGINS.items())
        )
        md.append(
            f"Lead, {name.replace('_', ' ')} (points): "
            + "; ".join(
                f"{s}: " + ", ".join(f"{c} {v:+.1f}" for c, v in ld.items()) for s, ld in per_split.items()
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
