"""Fill README.md's numbers from a release's own files, so they cannot drift from it.

    python scripts/readme_tables.py            # rewrite the blocks of README.md
    python scripts/readme_tables.py --check    # exit 1 if a block differs from its release

README.md marks each generated block with the release it describes:

    <!-- table:counts releases/v2 -->
    ...
    <!-- /table:counts -->

Blocks: ``releases`` (every release: generator, replay model, rows), ``summary`` (rows, episodes,
excluded), ``counts`` (rows per split and qtype, the paper's totals, the balance), ``audit`` (best
text-only baseline per type and split, from ``audit.json``), ``context`` (best context baseline,
ditto), ``fidelity`` (the replay's fidelity report the release carries as ``fidelity.json``,
written by ``make release``), ``containment`` (its containment table), ``states`` (object types
per episode in each of the three states, from the manifest). A block whose release is not built yet
holds a placeholder naming the command that fills it; ``tests/test_readme_numbers.py`` fails
when a built release's block is not what this script renders.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from qagen.plumbing.fileio import read_json  # noqa: E402
from qagen.plumbing.releases import release_dirs, replay_model_versions  # noqa: E402
from qagen.plumbing.schema import QA_SPLITS, QTYPES, QUESTION_QTYPES  # noqa: E402
from qagen.release.audit import KNOWN_LIMITS  # noqa: E402
from qagen.release.audit_context import context_summary_markdown  # noqa: E402
from qagen.release.stats import PAPER_TOTALS  # noqa: E402

# The commit that made each release whose files no later commit reproduces (README, "Releases").
MADE_BY = {"v1": "commit `799c92a`"}
BLOCK = re.compile(r"<!-- table:(\w+) (\S+) -->\n(.*?)<!-- /table:\1 -->", re.S)
SPLITS = (*QA_SPLITS, "ood")


def placeholder(release: str) -> str:
    return (f"_Not built yet: `make release RELEASE={release}`, then `python scripts/readme_tables.py` "
            "fills this from its files._\n")


def _ordered(qtypes) -> list[str]:
    return sorted(qtypes, key=lambda q: (QUESTION_QTYPES + (q,)).index(q))


def releases(release: Path, name: str) -> str:
    """Every release beside ``release`` (newest first), and ``release`` itself if not built yet."""
    lines = ["| release | generator | replay model | rows | made by |", "| --- | --- | --- | ---: | --- |"]
    built = release_dirs(release.parent)
    if release not in built:
        lines.append(f"| `{name}` | not built yet | | | `make release RELEASE={name}` |")
    for r in reversed(built):
        m = read_json(r / "manifest.json")
        models = ", ".join(sorted(set(replay_model_versions(m).values())))
        rows = sum(s["rows"] for s in m["splits"].values())
        made = MADE_BY.get(r.name, "`make release` at the commit that adds it")
        lines.append(f"| [`{r.parent.name}/{r.name}`]({r.parent.name}/{r.name}/README.md) | "
                     f"{m['generator_version']} | {models} | {rows:,} | {made} |")
    return "\n".join(lines) + "\n"


def summary(release: Path, name: str) -> str:
    m = read_json(release / "manifest.json")
    eps = {s: m["splits"][s]["episodes"] for s in QA_SPLITS}
    total = sum(s["rows"] for s in m["splits"].values())
    excluded = len(m["excluded"])
    return (f"`{name}`: {total:,} rows in {len(m['shards'])} shards, generator {m['generator_version']}, "
            f"`--max-per-type {m['max_per_type']} --seed {m['seed']}`.\n\n"
            f"{sum(eps.values()):,} episodes (train {eps['train']:,}, valid_seen {eps['valid_seen']:,}, "
            f"valid_unseen {eps['valid_unseen']:,}), {excluded or 'none'} excluded.\n")


def counts(release: Path, name: str) -> str:
    m = read_json(release / "manifest.json")
    sp = m["splits"]
    lines = ["| qtype | train | valid_seen | valid_unseen | ood |", "|---|---:|---:|---:|---:|"]
    for q in QTYPES:
        n = [sp.get(s, {}).get("counts", {}).get(q, 0) for s in SPLITS]
        lines.append(f"| {q} | " + " | ".join(f"{x:,}" for x in n) + " |")
    rows = [sp.get(s, {}).get("rows", 0) for s in SPLITS]
    lines.append("| **total** | " + " | ".join(f"**{x:,}**" for x in rows) + " |")
    nine = {s: sum(sp[s]["counts"].get(q, 0) for q in QUESTION_QTYPES) for s in QA_SPLITS}
    lines.append("| nine question types | " + " | ".join(f"{nine[s]:,}" for s in QA_SPLITS) + " | – |")
    lines.append("| paper, nine question types | " + " | ".join(f"{PAPER_TOTALS[s]:,}" for s in QA_SPLITS)
                 + " | – |")
    vs = ", ".join(f"{abs(1 - nine[s] / PAPER_TOTALS[s]):.1%} "
                   f"{'fewer' if nine[s] <= PAPER_TOTALS[s] else 'more'} ({s})" for s in QA_SPLITS)
    yes_no = [b for s in QA_SPLITS for b in sp[s].get("balance", {}).values() if "yes" in b]
    first = [b for s in QA_SPLITS for b in sp[s].get("balance", {}).values() if "first" in b]
    text = "\n".join(lines) + f"\n\nThe nine question types have {vs} rows than the paper's static set."
    if yes_no and first:
        share = sum(b["first"] for b in first) / sum(b["first"] + b["second"] for b in first)
        equal = all(b["yes"] == b["no"] for b in yes_no)
        text += (" Yes and no are exactly equal per type and split" if equal
                 else " Yes and no are not equal in every type and split (the card's balance tables)")
        text += f"; the first option of an either/or is the answer {share:.1%} of the time."
    return text + "\n"


def audit(release: Path, name: str) -> str:
    if not (release / "audit.json").is_file():
        return f"_`{name}` has no `audit.json`: `qagen audit {name} --write-card` writes it._\n"
    a = read_json(release / "audit.json")
    splits = a["eval_splits"]
    lines = ["| qtype | chance | " + " | ".join(f"best, {s}" for s in splits) + " | target |",
             "| --- | ---: |" + " ---: |" * len(splits) + " ---: |"]
    worst: dict[str, float] = {}
    for q in _ordered(a["qtypes"]):
        e = a["qtypes"][q]
        cells = []
        for s in splits:
            r = e["splits"].get(s)
            cells.append("–" if r is None else f"{r['best']:.3f} ({r['best_baseline']})")
            if r is not None and e["kind"] in ("yes_no", "either_or"):
                worst[e["kind"]] = max(worst.get(e["kind"], 0.0), r["best"])
        target = "–" if e["target"] is None else f"≤ {e['target']:.2f}"
        lines.append(f"| {q} | {e['chance']:.3f} | " + " | ".join(cells) + f" | {target} |")
    notes = [f"`{q}`: {why}" for q, why in KNOWN_LIMITS.items()]
    return ("\n".join(lines) + "\n\nThe paper's blind model reached .63 on object yes/no; here the best "
            f"text-only baseline reaches {worst.get('yes_no', 0):.3f} on a yes/no type and "
            f"{worst.get('either_or', 0):.3f} on an either/or type."
            + (" Known limits: " + "; ".join(notes) if notes else "") + "\n")


def context(release: Path, name: str) -> str:
    if not (release / "audit.json").is_file():
        return f"_`{name}` has no `audit.json`: `qagen audit {name} --write-card` writes it._\n"
    a = read_json(release / "audit.json")
    if "context_baselines" not in a:
        return (f"_`{name}/audit.json` predates the context baselines (`qagen audit {name} --write-card` "
                "adds them)._\n")
    t = a["context_targets"]
    missed = a.get("context_missed", [])
    verdict = ("every room-type baseline is within its target on both validation splits" if not missed
               else "over their target: " + ", ".join(f"`{m['qtype']}` on `{m['split']}` ({m['best']:.3f})"
                                                      for m in missed))
    return (context_summary_markdown(a, _ordered(a["qtypes"]))
            + f"\n\nTargets: best room-type baseline ≤ {t['yes_no']:.2f} (yes/no), ≤ {t['either_or']:.2f} "
            f"(either/or); the scene baseline on `{t['scene']['split']}` is reported against "
            f"{t['scene']['target']:.2f}. In `{name}`, {verdict}.\n")


def _pct(v) -> str:
    return "n/a" if v is None else f"{100 * v:.2f} %"


def _f(v, unit: str = "") -> str:
    return "n/a" if v is None else f"{v:.2f}{unit}"


def fidelity(release: Path, name: str) -> str:
    if not (release / "fidelity.json").is_file():
        return (f"_`{name}` has no `fidelity.json`: `make release RELEASE={name}` keeps the replay's "
                "report there._\n")
    rep = read_json(release / "fidelity.json")
    f = rep["floors"]
    lines = ["| split | GotoLocation end pose | interaction target visible | first pickup in bbox ± 5 px "
             "| median pickup centre error | receptacle visible from its openable pose |",
             "| --- | ---: | ---: | ---: | ---: | ---: |",
             f"| floor | ≥ {_pct(f['goto_pose'])} | ≥ {_pct(f['target_visible'])} | "
             f"≥ {_pct(f['first_pickup_in_bbox'])} | < {f['median_pickup_error_px']:g} px | "
             f"≥ {_pct(f['receptacle_visible'])} |"]
    boxes = ["| split | targets | median IoU | movable | static | width ratio | height ratio | centre error "
             "| worst movable types (≥ 20 interactions) |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
             f"| floor | | ≥ {f['median_iou']:g} | ≥ {f['median_iou']:g} | | | | | none below "
             f"{f['movable_type_iou'][0]:.2f} |"]
    seen = []
    for split, by in rep["splits"].items():
        for backend, m in by.items():
            label = split if len(by) == 1 else f"{split} ({backend})"
            lines.append(f"| {label} | {_pct(m['goto_pose'])} | {_pct(m['target_visible'])} | "
                         f"{_pct(m['first_pickup_in_bbox'])} | {_f(m['median_pickup_error_px'], ' px')} | "
                         f"{_pct(m['receptacle_visible'])} |")
            b = m["boxes"]
            worst = sorted((r["median_iou"], t) for t, r in b["types"].items()
                           if r["movable"] and r["n"] >= f["movable_type_iou"][1])[:3]
            boxes.append(f"| {label} | {b['all']['n']:,} | {_f(b['all']['median_iou'])} | "
                         f"{_f(b['movable']['median_iou'])} | {_f(b['static']['median_iou'])} | "
                         f"{_f(b['all']['width_ratio'])} | {_f(b['all']['height_ratio'])} | "
                         f"{_f(b['all']['centre_error_px'], ' px')} | "
                         + ", ".join(f"{t} {v:.2f}" for v, t in worst) + " |")
            seen.append(f"{m['types_seen_per_episode']['p50']:g} types and "
                        f"{m['visible_objects_per_state']['p50']:g} objects ({label})")
    return ("\n".join(lines) + "\n\nEach interaction's projected target box (`states.target_bbox`) against "
            "the box ALFRED recorded, targets not cut by the frame edge (medians):\n\n" + "\n".join(boxes)
            + "\n\nMedian distinct object types an episode sees, and objects in view per state: "
            + ", ".join(seen) + ".\n")


def containment(release: Path, name: str) -> str:
    rep = read_json(release / "fidelity.json") if (release / "fidelity.json").is_file() else {}
    if "containment" not in rep:
        return f"_`{name}`'s `fidelity.json` has no containment table (`replay report --alfred` adds it)._\n"
    from replay.report import containment_markdown

    c = rep["containment"]
    return (containment_markdown(c) + "\n\nTrusted to hide what they hold "
            f"(precision ≥ {c['precision_floor']:g} "
            f"on train and both valid splits): {', '.join(c['trusted']) or 'none'}.\n")


def states(release: Path, name: str) -> str:
    from qagen.release.card_tables import states_table

    m = read_json(release / "manifest.json")
    if not any("object_states" in m["splits"].get(s, {}) for s in QA_SPLITS):
        return f"_`{name}` predates the three object states (generator 3)._\n"
    return states_table(m) + "\n"


RENDER = {"releases": releases, "summary": summary, "counts": counts, "audit": audit, "context": context,
          "fidelity": fidelity, "containment": containment, "states": states}


def fill(text: str, root: Path = ROOT) -> str:
    """README text with every block rendered from its release (or a placeholder if not built)."""
    def one(m: re.Match) -> str:
        name, rel = m.group(1), m.group(2)
        release = root / rel
        built = (release / "manifest.json").is_file() or name == "releases"
        body = RENDER[name](release, rel) if built else placeholder(rel)
        return f"<!-- table:{name} {rel} -->\n{body}<!-- /table:{name} -->"

    return BLOCK.sub(one, text)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--readme", type=Path, default=ROOT / "README.md")
    ap.add_argument("--root", type=Path, help="the folder that holds releases/ (default: the file's own)")
    ap.add_argument("--check", action="store_true", help="exit 1 if README.md differs from its releases")
    args = ap.parse_args()
    text = args.readme.read_text()
    new = fill(text, args.root or args.readme.resolve().parent)
    if args.check:
        if new != text:
            print(f"{args.readme}: tables differ from their releases; "
                  "run python scripts/readme_tables.py", file=sys.stderr)
            return 1
        return 0
    if new != text:
        args.readme.write_text(new)
        print(f"wrote {args.readme}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
