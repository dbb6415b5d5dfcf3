"""Can the extended types' answers be read from the symbolic arm's text? A rule per type, run on
every row of an extended folder's split, over the ``symbolic_tokens`` text the trainer would give
the episode (with and without ``frame_instances`` / ``frame_plan_steps``):

- ``count``: the highest number written after the type's words ("apple 3"; 1: the type alone; 0: none);
- ``take_out``: the first object picked up after the last "open <container>" before it;
- ``object_state_yes_no``: "yes" exactly when "<verb> <object>" is a phrase of the text;
- ``order_yes_no`` / ``order_either_or``: the first phrases of the two steps, in text order;
- ``seen_by``: "yes" exactly when the type's words come before the step's phrase.

A step's text becomes its phrase by dropping articles, saying "in" / "on" as "into" (the
text's "put cup into fridge" for the plan's "put the cup in the fridge") and "toggle" as "turn
on"; a sliced object's phrase matches its type's ("pick up sliced apple" for "pick up the
apple"). The share a rule gets right says whether the evidence is in the text (a rule that misses
may still be learnable: the model need not use these rules; a rule at 100 % shows that nothing
else is needed).

    python benchmarks/extended_frame_evidence.py --extended build/ext/extended --replay build/replay
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from qagen.plumbing.text import words_of_type  # noqa: E402

ARTICLES = re.compile(r"\b(the|a|an) ")


def phrase(step: str) -> str:
    """A question's step text as the symbolic text writes it ("toggle" is the low action's "turn on")."""
    p = re.sub(r" (in|on) ", " into ", ARTICLES.sub("", step))
    return re.sub(r"^toggle ", "turn on ", p)


def first(phrases: list[str], p: str) -> int | None:
    """The first phrase that is the step: a plan step names a sliced object by its type ("pick up
    apple" for the text's "pick up sliced apple")."""
    def same(x: str) -> bool:
        x = re.sub(r"\b(sliced|cracked) ", "", x)
        return x == p or x.startswith(p + " into ")

    return next((i for i, x in enumerate(phrases) if same(x)), None)


def first_type(phrases: list[str], words: str) -> int | None:
    return next((i for i, x in enumerate(phrases) if x == words or re.fullmatch(rf"{words} \d+", x)), None)


def derive(qtype: str, question: str, objects: list[str], phrases: list[str]) -> str | None:
    """The answer a rule reads from the text (None: the rule cannot say)."""
    if qtype == "count":
        w = words_of_type(objects[0])
        nums = [int(m[1]) for x in phrases if (m := re.fullmatch(rf"{w} (\d+)", x))]
        return str(max(nums, default=int(w in phrases)))
    if qtype == "take_out":
        c = phrase(re.match(r"what did you take out of (.+)\?$", question)[1])
        opened = [i for i, x in enumerate(phrases) if x == f"open {c}"]
        for i in opened[::-1]:
            got = next((x[len("pick up "):] for x in phrases[i:] if x.startswith("pick up ")), None)
            if got:
                return f"{'an' if got[0] in 'aeiou' else 'a'} {got}"
        return None
    if qtype == "object_state_yes_no":
        verb, obj = re.match(r"did you (\w+) the (.+)\?$", question).groups()
        return "yes" if f"{verb} {obj}" in phrases or any(x.startswith(f"{verb} {obj} ") for x in phrases) \
            else "no"
    if qtype in ("order_yes_no", "order_either_or"):
        pat = r"did you (.+) before you (.+)\?$" if qtype == "order_yes_no" else \
            r"which did you do first, (.+) or (.+)\?$"
        a, b = re.match(pat, question).groups()
        ia, ib = first(phrases, phrase(a)), first(phrases, phrase(b))
        if ia is None or ib is None:
            return None
        if qtype == "order_yes_no":
            return "yes" if ia < ib else "no"
        return a if ia < ib else b
    if qtype == "seen_by":
        t, step = re.match(r"had you seen an? (.+) before you (.+)\?$", question).groups()
        i_step = first(phrases, phrase(step))
        i_t = first_type(phrases, t)
        if i_step is None:
            return None
        return "yes" if i_t is not None and i_t < i_step else "no"
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--extended", required=True, help="a folder of the extended config")
    ap.add_argument("--replay", required=True)
    ap.add_argument("--split", default="valid_seen")
    a = ap.parse_args(argv)
    from qagen.release.stats import read_split
    from qagen.train.data import read_extended
    from qagen.train.feature_base import FeatureMissing
    from qagen.train.symbolic_text import SymbolicTokenFeatures

    rows = read_extended(a.extended, a.split)  # checks the folder's config
    rows = read_split(a.extended, a.split, ["question_id", "episode_id", "qtype", "question", "answer",
                                            "objects"]).to_pandas().sort_values("question_id")
    variants = {
        "types (the nine's text)": SymbolicTokenFeatures(a.replay, 10_000),
        "instances + plan steps": SymbolicTokenFeatures(a.replay, 10_000, instances=True, plan_steps=True),
    }
    print(f"{a.split}: {len(rows)} rows of {a.extended}\n")
    print("| qtype | rows | " + " | ".join(f"{v}: right / no answer" for v in variants) + " |")
    print("|---|---:|" + "---:|" * len(variants))
    from qagen.corpus.extended import NAMES

    for q in [q for q in NAMES if q in set(rows["qtype"])]:
        part = rows[rows["qtype"] == q]
        cells = []
        for src in variants.values():
            right = none = 0
            for r in part.itertuples():
                try:
                    phrases = src.frames(a.split, r.episode_id).split(", ")
                except FeatureMissing:
                    none += 1
                    continue
                got = derive(q, r.question, list(r.objects), phrases)
                none += got is None
                right += got is not None and got.lower() == r.answer.lower()
            cells.append(f"{100 * right / len(part):.1f} % / {100 * none / len(part):.1f} %")
        print(f"| {q} | {len(part)} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
