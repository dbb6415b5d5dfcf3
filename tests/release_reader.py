"""Answer a release's questions from its episode rows with nothing but pandas and pyarrow.

Run as ``python -I -S tests/release_reader.py RELEASE SITE_DIR...``: ``-I -S`` start Python with
no site-packages, no PYTHONPATH and no current folder; only the SITE_DIRs are put on the path,
without their ``.pth`` files, so an editable install of this project is not importable (asserted
below). Prints a JSON report: per valid split and qtype the accuracy of the reading, the share
of action questions, and what the episode rows hold as text.

The reading is what a model with perfect perception and memory would do: an object was there
iff some state's ``seen_types`` holds it. Action questions are read off the low actions and
their target types (navigation destinations are not in the rows: "go to the X" is answered by
whether X was in view at the end of a walk).
"""

from __future__ import annotations

import importlib.util
import json
import re
import sys

release, *site_dirs = sys.argv[1:]
sys.path.extend(site_dirs)
for name in ("qagen", "replay"):
    assert importlib.util.find_spec(name) is None, f"{name} must not be importable here"

import pandas as pd  # noqa: E402

SPLITS = ("valid_seen", "valid_unseen")


def words(t: str) -> str:
    """An AI2-THOR type as words: "ButterKnife" → "butter knife"."""
    return re.sub(r"(?<!^)(?=[A-Z])", " ", t).lower()


def key(words_or_type: str) -> str:
    """A type and the words a question names it by, alike: "TVStand" and "tv stand" → "tvstand",
    "AppleSliced" and "sliced apple" → "slicedapple"."""
    m = re.match(r"^(.+)Sliced$", words_or_type)
    return ("sliced" + m[1] if m else words_or_type).replace(" ", "").lower()


def facts(ep: pd.DataFrame) -> tuple[list[tuple[str, list[str]]], set[str]]:
    """An episode's interactions (action, target words) and what was in view at the end of each
    plan step made of navigation only."""
    inter = [(a, [words(t) for t in ts])
             for a, ts in zip(ep["action"], ep["action_targets"], strict=True) if len(ts)]
    nav = ep.groupby("high_idx")["action_targets"].apply(lambda s: all(len(x) == 0 for x in s))
    last = ep.groupby("high_idx").tail(1).set_index("high_idx")["seen_types"]
    return inter, {words(t) for h in nav[nav].index for t in last[h]}


def did(ep: tuple[list[tuple[str, list[str]]], set[str]], step: str) -> bool:
    """Whether the episode's rows show the simple step ``step`` (a plan step in words)."""
    inter, reached = ep
    m = re.match(r"^(pick up|slice|toggle|heat|cool|clean|go to) the (.+)$", step)
    p = re.match(r"^put the (.+) (?:in|on) the (.+)$", step)
    if p:
        return any(a == "PutObject" and ts == [p[1], p[2]] for a, ts in inter)
    if not m:
        return False
    verb, obj = m[1], m[2]
    if verb == "pick up":
        return any(a == "PickupObject" and ts[0] == obj for a, ts in inter)
    if verb == "slice":
        return any(a == "SliceObject" and ts[0] == obj for a, ts in inter)
    if verb == "toggle":
        return any(a == "ToggleObjectOn" and ts[0] == obj for a, ts in inter)
    if verb in ("heat", "cool", "clean"):
        place = {"heat": "microwave", "cool": "fridge", "clean": "sink basin"}[verb]
        return any(a == "PutObject" and ts[0] == obj and ts[1] == place for a, ts in inter)
    return obj in reached  # go to: in view at the end of a walk


def answer(q: pd.Series, ep: tuple, seen: set[str]) -> str:
    """The question's answer from its text and the episode's rows (``seen``: the types in view, as words)."""
    if q["qtype"] == "object_yes_no":
        return "yes" if key(re.match(r"^was there an? (.+)\?$", q["question"])[1]) in seen else "no"
    if q["qtype"] == "object_either_or":
        hits = [c for c in q["choices"] if key(c) in seen]
        return hits[0] if hits else q["choices"][0]
    if q["qtype"] == "simple_action_yes_no":
        return "yes" if did(ep, q["question"][len("did you "):-1]) else "no"
    if q["qtype"] == "simple_action_either_or":
        hits = [c for c in q["choices"] if did(ep, c)]
        return hits[0] if hits else q["choices"][0]
    return ""


report: dict = {"splits": {}}
text: set[str] = set()
for split in SPLITS:
    questions = pd.read_parquet(f"{release}/{split}")
    episodes = pd.read_parquet(f"{release}/episodes/{split}").sort_values(["episode_id", "state_idx"])
    groups = dict(tuple(episodes.groupby("episode_id")))
    seen = {e: {key(t) for t in set().union(*map(set, g["seen_types"]))} for e, g in groups.items()}
    by_episode = {e: facts(g) for e, g in groups.items()}
    joined = questions.merge(episodes[["episode_id"]].drop_duplicates(), on="episode_id", how="inner")
    assert len(joined) == len(questions), "every question's episode has rows"
    asked = joined[joined["qtype"].isin(["object_yes_no", "object_either_or", "simple_action_yes_no",
                                         "simple_action_either_or"])]
    got = [answer(q, by_episode[q["episode_id"]], seen[q["episode_id"]]) for _, q in asked.iterrows()]
    correct = pd.Series([g == a for g, a in zip(got, asked["answer"], strict=True)], index=asked.index)
    per = {q: {"rows": int(len(c)), "accuracy": round(float(c.mean()), 4)}
           for q, c in correct.groupby(asked["qtype"])}
    objects = asked["qtype"].str.startswith("object_")
    report["splits"][split] = {
        "questions": int(len(questions)),
        "object_accuracy": round(float(correct[objects].mean()), 4),
        "object_rows": int(objects.sum()),
        "action_share": round(float(questions["qtype"].str.contains("_action_").mean()), 4),
        "qtypes": per,
    }
    # every string the episode rows hold
    for col in episodes.columns:
        for v in episodes[col]:
            if isinstance(v, str):
                text.add(v)
            elif v is not None and not isinstance(v, (int, float)):
                text.update(x for x in v if isinstance(x, str))
    long = questions.loc[questions["qtype"] == "long_summary", "answer"]
    blob = "\n".join(sorted(text)).lower()
    report["splits"][split]["long_summaries_in_rows"] = int(sum(s in blob for s in long))
    steps = questions.loc[questions["qtype"].str.contains("_just_"), "answer"].unique()
    report["splits"][split]["step_texts_in_rows"] = int(sum(s in blob for s in steps))
report["strings_with_a_space"] = sorted(s for s in text if " " in s)[:5]
report["qagen_imported"] = any(m == "qagen" or m.startswith("qagen.") for m in sys.modules)
print(json.dumps(report, indent=1, sort_keys=True))
