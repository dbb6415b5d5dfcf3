"""The report of ``zero_shot.py``: one table per seed, the held-out recall differences between the
arms, and the mean ± sd of every arm's held-out metrics over the seeds. Nothing here trains."""

from __future__ import annotations

import statistics

ARMS = ("keep", "drop", "temporal", "nontemporal", "reference")



def _pct(m: dict, key: str) -> str:
    return "–" if key not in m else f"{(m[key] if key == 'bleu' else 100 * m[key]):.1f}"


def seed_table(seed: int, runs: dict[str, dict], types: list[str]) -> list[str]:
    lines = [
        f"**Seed {seed}, holdout set {seed}: {', '.join(types)}** — long summaries of the held-out "
        "episodes (EM = exact match %, recall = held-out object recall % (n), other = recall of the "
        "other candidate types %, ROUGE-L F %, BLEU); temporal = just-before/after accuracy % on "
        "those episodes",
        "",
        "| arm | seen EM | seen recall | seen other | seen ROUGE-L | seen BLEU | seen temporal "
        "| unseen EM | unseen recall | unseen other | unseen ROUGE-L | unseen BLEU | unseen temporal |",
        "|---|" + "---:|" * 12,
    ]
    for arm, r in runs.items():
        cells = []
        for c in ("seen", "unseen"):
            m = r["zero_shot"][c]["held_out"]
            hr, orc = m["held_out_recall"], m["other_types_recall"]
            t = m.get("qa", {}).get("temporal", {})
            cells += [
                f"{_pct(m, 'accuracy')} ({m['n']})",
                f"{_pct(hr, 'recall')} ({hr['n']})",
                _pct(orc, "recall"),
                _pct(m, "rougeL"),
                _pct(m, "bleu"),
                _pct(t, "accuracy"),
            ]
        lines.append(f"| {arm} | " + " | ".join(cells) + " |")
    other = [
        "",
        "Other episodes (no held-out type in the reference): long-summary EM % / other-types recall % / "
        "ROUGE-L, seen | unseen: "
        + "; ".join(
            f"{arm} "
            + " | ".join(
                f"{_pct(r['zero_shot'][c]['other'], 'accuracy')} / "
                f"{_pct(r['zero_shot'][c]['other']['other_types_recall'], 'recall')} / "
                f"{_pct(r['zero_shot'][c]['other'], 'rougeL')}"
                for c in ("seen", "unseen")
            )
            for arm, r in runs.items()
        ),
    ]
    return lines + other


def deltas(runs: dict[str, dict]) -> dict[str, dict[str, float | None]]:
    """Held-out recall differences (points) behind the paper's three claims, per column."""

    def rec(arm: str, c: str) -> float | None:
        r = runs.get(arm)
        m = r and r["zero_shot"][c]["held_out"]["held_out_recall"]
        return 100 * m["recall"] if m and "recall" in m else None

    out: dict[str, dict[str, float | None]] = {}
    for name, (x, y) in {
        "keep-drop": ("keep", "drop"),
        "temporal-drop": ("temporal", "drop"),
        "nontemporal-drop": ("nontemporal", "drop"),
        "temporal-nontemporal": ("temporal", "nontemporal"),
        "reference-keep": ("reference", "keep"),
    }.items():
        out[name] = {}
        for c in ("seen", "unseen"):
            vx, vy = rec(x, c), rec(y, c)
            out[name][c] = None if vx is None or vy is None else round(vx - vy, 1)
    return out


# The columns of the mean ± sd table: (label, metric path under zero_shot[split]["held_out"]).
SUMMARY_COLUMNS = (
    ("recall", ("held_out_recall", "recall")),
    ("ROUGE-L", ("rougeL",)),
    ("BLEU", ("bleu",)),
    ("temporal", ("qa", "temporal", "accuracy")),
)


def _metric(run: dict, split: str, path: tuple[str, ...]) -> float | None:
    m = run["zero_shot"][split]["held_out"]
    for key in path:
        if not isinstance(m, dict) or key not in m:
            return None
        m = m[key]
    return float(m) if path == ("bleu",) else 100 * float(m)


def _mean_sd(values) -> dict | None:
    xs = [x for x in values if x is not None]
    if not xs:
        return None
    return {
        "mean": round(statistics.fmean(xs), 1),
        "sd": round(statistics.stdev(xs), 1) if len(xs) > 1 else None,
        "n": len(xs),
        "min": round(min(xs), 1),
        "max": round(max(xs), 1),
    }


def summarize(by_seed: dict[int, dict[str, dict]]) -> dict:
    """Per arm and split, each column's mean, sd (sample), min and max over the seeds that ran
    the arm, and the same for the recall differences of :func:`deltas` (like the paper's Table 3,
    whose cells are means ± sd over runs)."""
    arms = [a for a in ARMS if any(a in runs for runs in by_seed.values())]
    out: dict = {"arms": {}, "deltas": {}, "seeds": sorted(by_seed)}
    for arm in arms:
        runs = [runs[arm] for _, runs in sorted(by_seed.items()) if arm in runs]
        out["arms"][arm] = {
            split: {
                label: _mean_sd(_metric(r, split, path) for r in runs) for label, path in SUMMARY_COLUMNS
            }
            for split in ("seen", "unseen")
        }
    per_seed = [deltas(runs) for _, runs in sorted(by_seed.items())]
    for name in per_seed[0] if per_seed else ():
        out["deltas"][name] = {
            split: _mean_sd(d[name][split] for d in per_seed) for split in ("seen", "unseen")
        }
    return out


def _cell(s: dict | None) -> str:
    if s is None:
        return "–"
    sd = f" ± {s['sd']:.1f}" if s["sd"] is not None else ""
    return f"{s['mean']:.1f}{sd} ({s['min']:.1f}–{s['max']:.1f})"


def summary_table(summary: dict) -> list[str]:
    seeds = ", ".join(map(str, summary["seeds"]))
    cols = [f"{split} {label}" for split in ("seen", "unseen") for label, _ in SUMMARY_COLUMNS]
    lines = [
        f"**Mean ± sd (min–max) over seeds {seeds}** (seed s on holdout set s): long summaries of the "
        "held-out valid episodes, held-out object recall %, ROUGE-L F %, BLEU, temporal accuracy %",
        "",
        "| arm | runs | " + " | ".join(cols) + " |",
        "|---|---:|" + "---:|" * len(cols),
    ]
    for arm, per in summary["arms"].items():
        n = max((s["n"] for split in per.values() for s in split.values() if s), default=0)
        cells = [_cell(per[split][label]) for split in ("seen", "unseen") for label, _ in SUMMARY_COLUMNS]
        lines.append(f"| {arm} | {n} | " + " | ".join(cells) + " |")
    lines += ["", "Held-out recall differences (points), mean ± sd (min–max) over seeds, seen | unseen:", ""]
    lines += [
        f"- {name}: {_cell(d['seen'])} | {_cell(d['unseen'])}"
        for name, d in summary["deltas"].items()
        if d["seen"] or d["unseen"]
    ]
    return lines + [""]


def seed_md(seed: int, runs: dict, d: dict, types) -> list[str]:
    """One seed's part of the report: its table, recall differences, runs and commands."""
    md = seed_table(seed, runs, types)
    md += [
        "",
        "Held-out recall differences (points, seen / unseen): "
        + "; ".join(f"{k} {v['seen']} / {v['unseen']}" for k, v in d.items()),
        "",
    ]
    for arm, r in runs.items():
        md += [
            f"- {arm}: {r['episodes']} episodes ({r['holdout_train_episodes'] or 0} held out), "
            f"{r['examples_per_epoch']} examples/epoch, final loss {r['final_loss']:.3f}, "
            f"train {r['train_seconds']} s, eval {r['eval_seconds']} s",
        ]
    md += ["", "```", *(c for r in runs.values() for c in r["commands"]), "```", ""]
    return md
