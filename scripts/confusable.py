"""Regenerate ``qagen/data/confusable.json`` from ALFRED's train annotations (``qagen.corpus.confusable``).

    python scripts/confusable.py --alfred ../shared/alfred            # write the data file
    python scripts/confusable.py --alfred ../shared/alfred --count-drops --out build/confusable

``--count-drops`` also counts, per split, the complex-action candidate sentences (each aligned
annotation sentence of each plan step, as the generator pairs them) that do not name the step's
object or a confusable partner — what "complex action questions use only annotation sentences
that name the step's object" would drop — and writes ``<out>/drops.json`` / ``drops.md``.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from qagen.corpus.confusable import measure, names_type, partners  # noqa: E402
from qagen.plumbing.fileio import write_bytes, write_json  # noqa: E402
from qagen.sources.alfred import AlfredSource  # noqa: E402
from qagen.sources.episode import parse_episode  # noqa: E402

DATA = ROOT / "qagen" / "data" / "confusable.json"


def episodes(src: AlfredSource, split: str):
    # Archive order: neither the measurement nor the counts depend on it.
    for raw in src.iter_split(split):
        yield parse_episode(raw.data, split, raw.task_path, raw.source)


def count_drops(src: AlfredSource, splits: list[str]) -> dict:
    from qagen.corpus.questions.base import episode_facts

    out: dict = {}
    for split in splits:
        by_verb: Counter = Counter()
        dropped: Counter = Counter()
        dropped_any: Counter = Counter()
        distinct: set[str] = set()
        distinct_dropped: set[str] = set()
        for ep in episodes(src, split):
            try:
                facts = episode_facts(ep)
            except ValueError:
                continue
            for sents in facts.aligned.values():
                for step, s in zip(facts.steps, sents, strict=True):
                    by_verb[step.verb] += 1
                    distinct.add(s)
                    if not names_type(s, step.args[0]):
                        dropped[step.verb] += 1
                        distinct_dropped.add(s)
                        if not any(names_type(s, a) for a in step.args[1:]):
                            dropped_any[step.verb] += 1
        out[split] = {
            "candidates": sum(by_verb.values()),
            "dropped_first_argument": sum(dropped.values()),
            "dropped_no_argument": sum(dropped_any.values()),
            "distinct_sentences": len(distinct),
            "distinct_dropped": len(distinct_dropped),
            "per_verb": {
                v: {
                    "candidates": by_verb[v],
                    "dropped_first_argument": dropped[v],
                    "dropped_no_argument": dropped_any[v],
                }
                for v in sorted(by_verb)
            },
        }
    return out


def drops_markdown(drops: dict) -> str:
    lines = [
        "| split | verb | candidates | no first argument | no argument at all |",
        "|---|---|---:|---:|---:|",
    ]
    for split, d in drops.items():
        for v, c in d["per_verb"].items():
            lines.append(
                f"| {split} | {v} | {c['candidates']:,} | {c['dropped_first_argument']:,} "
                f"({c['dropped_first_argument'] / c['candidates']:.1%}) | {c['dropped_no_argument']:,} |"
            )
        lines.append(
            f"| {split} | **all** | {d['candidates']:,} | {d['dropped_first_argument']:,} "
            f"({d['dropped_first_argument'] / d['candidates']:.1%}) | {d['dropped_no_argument']:,} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--alfred", default=None, help="ALFRED archives folder (default: ALFRED_DATA or ../shared/alfred)"
    )
    ap.add_argument("--data", default=str(DATA), help="where the data file goes")
    ap.add_argument("--count-drops", action="store_true")
    ap.add_argument(
        "--splits", default="train,valid_seen,valid_unseen", help="splits the drops are counted on"
    )
    ap.add_argument("--out", default="build/confusable")
    a = ap.parse_args(argv)
    src = AlfredSource(a.alfred)
    result = measure(episodes(src, "train"))
    result["inputs"] = src.checksums(["train"])
    write_json(Path(a.data), result)
    print(f"wrote {a.data}: {len(result['pairs'])} pairs from {result['counts']['sentences']:,} sentences")
    for x, y in result["pairs"]:
        print(f"  {x} ~ {y}")
    if a.count_drops:
        # The file just written is what names_type reads; make sure this process sees it.
        import qagen.corpus.confusable as c

        c._shipped.cache_clear()
        assert partners(result["pairs"]) == c._shipped() or a.data != str(DATA)
        drops = count_drops(src, [s for s in a.splits.split(",") if s])
        out = Path(a.out)
        write_json(out / "drops.json", drops)
        write_bytes(out / "drops.md", (drops_markdown(drops) + "\n").encode())
        print(drops_markdown(drops))
    return 0


if __name__ == "__main__":
    sys.exit(main())
