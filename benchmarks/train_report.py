"""The report of ``train_symbolic_vs_blind.py``: the leads of one arm over another, their spread
over runs, the place arms' best yes/no type, the audit's baselines beside the temporal and
extended types, the learning curves, and the Markdown that says all of it. Nothing here trains;
``--report-only`` rebuilds a report from saved results with these functions alone."""

from __future__ import annotations

from pathlib import Path

from qagen.corpus.extended import NAMES as EXTENDED_QTYPES  # reported with --extended
from qagen.plumbing.fileio import read_json
from qagen.plumbing.schema import CATEGORY

TEMPORAL_QTYPES = [q for q, c in CATEGORY.items() if c == "temporal"]
YES_NO = [q for q in CATEGORY if q.endswith("_yes_no")]
ARMS = ("blind", "scene", "symbolic")
PLACE_ARMS = ("blind", "scene")
SCENE_MARGINS = {"object": 15.0, "action": 10.0}  # symbolic over scene, points
PLACE_YES_NO_MAX = 0.60  # what the scene and blind arms should stay at or under on yes/no types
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




def audit_baselines(release: str, qtypes, splits) -> dict:
    """``{qtype: {split: {"text": (best, name), "place": (best, name)}}}`` from the release's
    audit.json (text-only baselines, and those that also know the room or scene); {} without it."""
    path = Path(release) / "audit.json"
    if not path.exists():
        return {}
    per_qtype = read_json(path).get("qtypes", {})
    out: dict = {}
    for q in qtypes:
        for s in splits:
            d = (per_qtype.get(q) or {}).get("splits", {}).get(s)
            if not d:
                continue
            ctx = d.get("context") or {}
            out.setdefault(q, {})[s] = {
                "text": (d.get("best"), d.get("best_baseline")),
                "place": (ctx.get("best"), ctx.get("best_baseline")),
            }
    return out


def spread(leads: dict) -> dict:
    """Per comparison, split and category, over the runs: ``{"mean", "sd", "min", "worst_run",
    "runs"}`` of the lead in points (sd: the sample standard deviation, 0 for one run)."""
    import statistics

    out: dict = {}
    for name, per_run in leads.items():
        cells: dict = {}
        for key, per_split in per_run.items():
            for split, by_cat in per_split.items():
                for c, v in by_cat.items():
                    cells.setdefault((split, c), []).append((v, key))
        for (split, c), vals in sorted(cells.items()):
            xs = [v for v, _ in vals]
            worst = min(vals)
            out.setdefault(name, {}).setdefault(split, {})[c] = {
                "mean": round(statistics.fmean(xs), 1),
                "sd": round(statistics.stdev(xs), 1) if len(xs) > 1 else 0.0,
                "min": worst[0],
                "worst_run": worst[1],
                "runs": len(xs),
            }
    return out


def spread_table(sp: dict) -> list[str]:
    """Markdown: the lead per comparison, split and category, the worst run first."""
    if not sp:
        return []
    lines = [
        "| lead (points) | split | category | worst run | min | mean ± sd | runs |",
        "|---|---|---|---|---:|---:|---:|",
    ]
    for name, per_split in sp.items():
        for split, by_cat in per_split.items():
            for c, d in by_cat.items():
                lines.append(
                    f"| {name.replace('_', ' ')} | {split} | {c} | {d['worst_run']} | {d['min']:+.1f} | "
                    f"{d['mean']:+.1f} ± {d['sd']:.1f} | {d['runs']} |"
                )
    return [*lines, ""]


def extended_leads(runs_by_key: dict, arms, splits) -> dict:
    """``{run: {split: {qtype: {"blind", "scene", "symbolic", "symbolic_over_scene",
    "symbolic_over_blind", "n", "text_baseline", "room_baseline"}}}}``: each extended type's exact
    match % per arm at the last epoch, the symbolic arm's margins in points and the folder's best
    text-only and room baselines % (only the arms that ran, the baselines only with the folder's
    audit.json; {} without --extended)."""
    out: dict = {}
    for key, runs in runs_by_key.items():
        if not any("extended_scores" in r for r in runs.values()):
            continue
        for s in splits:
            sc = {f: runs[f].get("extended_scores", {}).get(s, {}) for f in arms}
            qtypes = [q for q in EXTENDED_QTYPES if any(q in sc[f] for f in arms)]
            for q in qtypes:
                cell = {f: round(100 * sc[f][q]["accuracy"], 1) for f in arms if q in sc[f]}
                for other in PLACE_ARMS:
                    if "symbolic" in cell and other in cell:
                        cell[f"symbolic_over_{other}"] = round(cell["symbolic"] - cell[other], 1)
                cell["n"] = max(sc[f][q].get("n", 0) for f in arms if q in sc[f])
                base = next((r["extended_baselines"][s].get(q, {}) for r in runs.values()
                             if r.get("extended_baselines", {}).get(s, {}).get(q)), {})
                for b in ("text", "room"):
                    if base.get(b) is not None:
                        cell[f"{b}_baseline"] = round(100 * base[b], 1)
                out.setdefault(key, {}).setdefault(s, {})[q] = cell
    return out


def extended_table(leads: dict, arms) -> list[str]:
    """Markdown: per run, split and extended type, each arm's exact match % and the margins."""
    if not leads:
        return []
    margins = [f"symbolic − {o} (points)" for o in PLACE_ARMS if o in arms and "symbolic" in arms]
    lines = [
        "Extended types at the last epoch, exact match % (count: the same number; take out: the "
        "same object), the symbolic arm's margins, and the folder's best text-only and room "
        "baselines (its audit.json):",
        "",
        "| " + " | ".join(["run", "split", "qtype", "n", *arms, *margins, "text-only", "room"]) + " |",
        "|---|---|---|---:|" + "---:|" * (len(arms) + len(margins) + 2),
    ]
    for key, per_split in leads.items():
        for s, per_q in per_split.items():
            for q, c in per_q.items():
                cells = [f"{c[f]:.1f}" if f in c else "-" for f in arms]
                cells += [f"{c[f'symbolic_over_{o}']:+.1f}" if f"symbolic_over_{o}" in c else "-"
                          for o in PLACE_ARMS if o in arms and "symbolic" in arms]
                cells += [f"{c[f'{b}_baseline']:.1f}" if f"{b}_baseline" in c else "-"
                          for b in ("text", "room")]
                lines.append(f"| {key} | {s} | {q} | {c['n']} | " + " | ".join(cells) + " |")
    return [*lines, ""]




def leads_of(runs_by_key: dict, arms, splits) -> dict:
    """``{"symbolic_over_blind" | "symbolic_over_scene": {run: {split: {category: points}}}}``,
    for the arms that ran."""
    leads: dict = {}
    for seed, runs in runs_by_key.items():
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
    return leads


def margins_met(leads: dict, margin: float) -> tuple[bool, bool]:
    """(symbolic leads blind by ``margin`` on both categories, symbolic leads scene by
    SCENE_MARGINS), in every run and split; a comparison that did not run is met."""
    blind_ok = all(
        len(v) == 2 and all(x >= margin for x in v.values())
        for per_seed in leads.get("symbolic_over_blind", {}).values()
        for v in per_seed.values()
    )
    scene_ok = all(
        all(v.get(c, -1e9) >= m for c, m in SCENE_MARGINS.items())
        for per_seed in leads.get("symbolic_over_scene", {}).values()
        for v in per_seed.values()
    )
    return blind_ok, scene_ok


def place_yes_no_max(runs_by_key: dict, splits) -> dict:
    """The place arms' best yes/no type, per run, arm and split: ``{"qtype", "accuracy"}``."""
    out: dict = {}
    for seed, runs in runs_by_key.items():
        for arm in (f for f in PLACE_ARMS if f in runs):
            for s in splits:
                accs = {q: v["accuracy"] for q, v in runs[arm]["scores"][s].items() if q in YES_NO}
                if accs:
                    q = max(accs, key=accs.get)
                    best = {"qtype": q, "accuracy": accs[q]}
                    out.setdefault(seed, {}).setdefault(arm, {})[s] = best
    return out


def runs_markdown(runs_by_key: dict, arms, splits) -> list[str]:
    """Per run: each split's accuracy table, then each arm's steps, seconds and commands."""
    from qagen.train.metrics import markdown_table

    md: list[str] = []
    for seed, runs in runs_by_key.items():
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
                f"eval {r['eval_seconds']} s; settings: `{r['config']}`",
                "",
                "  ```",
                *([f"  {r['train_cmd']}"] if "train_cmd" in r else []),
                f"  {r['eval_cmd']}",
                "  ```",
            ]
        md.append("")
    return md


def temporal_table(runs_by_key: dict, arms, splits, temporal, baselines: dict) -> list[str]:
    """Markdown: each temporal type's last-epoch accuracy per run beside the audit's baselines."""
    if not temporal:
        return []
    md = [
        "Temporal types at the last epoch, exact match % per seed (blind / scene / symbolic), "
        "beside the best text-only baseline of the release's audit.json and its best baseline "
        "that also knows the room or scene:",
        "",
        "| qtype | split | " + " | ".join(f"seed {s}" for s in runs_by_key) + " | text-only | place |",
        "|---|---|" + "---:|" * (len(runs_by_key) + 2),
    ]
    for q in temporal:
        for s in splits:
            cells = []
            for runs in runs_by_key.values():
                sc = {f: runs[f]["scores"][s] for f in arms}
                cells.append(
                    " / ".join(f"{100 * sc[f][q]['accuracy']:.1f}" if q in sc[f] else "-" for f in arms)
                )
            b = baselines.get(q, {}).get(s, {})
            fmt = lambda v: f"{100 * v[0]:.1f} ({v[1]})" if v and v[0] is not None else "-"  # noqa: E731
            row = [q, s, *cells, fmt(b.get("text")), fmt(b.get("place"))]
            md.append("| " + " | ".join(row) + " |")
    md.append("")
    return md


def verdict_lines(leads: dict, place_yes_no: dict, margin: float) -> list[str]:
    """One line per comparison and run (its leads and what they had to reach), then one per run
    with the place arms' best yes/no type."""
    md: list[str] = []
    for name, per_seed in leads.items():
        need = (
            f"needed: {margin:+.1f}"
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
    for seed, per in place_yes_no.items():
        md.append(
            f"Best yes/no type of the place arms, seed {seed}: "
            + "; ".join(
                f"{arm} {s} {v['qtype']} {100 * v['accuracy']:.1f}"
                for arm, d in per.items()
                for s, v in d.items()
            )
            + f" (at most {100 * PLACE_YES_NO_MAX:.0f} expected)"
        )
    return md


def judge(report: dict, a, arms, splits) -> None:
    """Adds the leads, their spread, the place arms' best yes/no types and the verdicts."""
    leads = leads_of(report["runs"], arms, splits)
    report["lead_points"] = leads
    report["lead_spread"] = spread(leads)
    blind_ok, scene_ok = margins_met(leads, a.margin)
    report["scene_margins_met"] = scene_ok if "symbolic_over_scene" in leads else None
    place_yes_no = place_yes_no_max(report["runs"], splits)
    report["place_yes_no_max"] = place_yes_no
    bests = [v for per in place_yes_no.values() for d in per.values() for v in d.values()]
    report["place_yes_no_ok"] = all(v["accuracy"] <= PLACE_YES_NO_MAX for v in bests) if bests else None
    report["passed"] = blind_ok and (scene_ok or not a.require_scene_margins)


def markdown(report: dict, a, arms, keys, splits, png: Path, temporal) -> list[str]:
    """report.md's lines."""
    md = [
        f"# tiny T5: {' / '.join(arms)} frames ("
        f"{a.eval_episodes or 'all'} episodes per split; runs {', '.join(keys)})",
        "",
        f"Learning curves: `{png}`. "
        + (
            "Rebuilt from the saved seed results (--report-only)."
            if a.report_only
            else f"Wall time of the whole benchmark: {report['wall_seconds']:.0f} s "
            f"({a.jobs if len(keys) > 1 else 1} run(s) at a time)."
        ),
        "",
        *spread_table(report["lead_spread"]),
        *runs_markdown(report["runs"], arms, splits),
        *temporal_table(report["runs"], arms, splits, temporal, report["temporal_baselines"]),
        *extended_table(report["extended_leads"], arms),
        *verdict_lines(report["lead_points"], report["place_yes_no_max"], a.margin),
    ]
    md.append("")
    return md
